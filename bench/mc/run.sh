#!/usr/bin/env bash
# Monte Carlo radiosity bars (issue 9), in one run, for BENCHMARKS.md.
# Usage: bash bench/mc/run.sh [OUT_DIR] [PARTS]   (repository root; quiet machine; release build)
#   PARTS: any of "error scale cornell10k cornell1m cornell1m16x cornell1mfixed" (default: all
#   but cornell1mfixed)
# Needs python3 with numpy and matplotlib: created here in bench/.venv-mc from PyPI.
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:-target/mc}
PARTS=${2:-"error scale cornell10k cornell1m cornell1m16x"}
mkdir -p "$OUT"
BIN=target/release/radiosity
[ -x "$BIN" ] || cargo build --release -p radiosity-cli
if [ ! -x bench/.venv-mc/bin/python ]; then
  python3 -m venv bench/.venv-mc
  bench/.venv-mc/bin/pip install -q numpy matplotlib
fi
PY=bench/.venv-mc/bin/python
echo "== machine: $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%FT%TZ), $(git rev-parse --short HEAD)"
timed() { # out-json, then the command: wall s and peak RSS (KB) into OUT_JSON.time
  local t=$1; shift
  /usr/bin/time -f '{"wall_s": %e, "max_rss_kb": %M}' -o "$t.time" "$@"
}

for part in $PARTS; do case $part in
error)
  # Error against rays: Cornell box at 1,000 elements, reference = direct solver with exact
  # factors (8 x 8 visibility samples) on the same mesh.
  # (Monte Carlo probes exposed areas with seed 0 whatever --seed: the same system as this.)
  $BIN solve cornell --elements 1000 --solver direct --form-factors exact --visibility-rays 8 \
    -q -o "$OUT/err_ref.json" --elements-out "$OUT/err_ref.npy"
  for solver in mc-shooting mc-gathering; do for sampler in random sobol; do
    for rays in 10000 30000 100000 300000 1000000 3000000 10000000 30000000; do
      $BIN solve cornell --elements 1000 --solver $solver --sampler $sampler --rays $rays \
        --seed 7 -q -o "$OUT/err.json" --stats "$OUT/err_${solver}_${sampler}_${rays}.st.json" \
        --elements-out "$OUT/err_${solver}_${sampler}_${rays}.npy"
    done
  done; done
  $PY bench/mc/plot.py error "$OUT"
  ;;
scale)
  # Time and memory against elements on a generated interior (10,218 polygons, 12 lights),
  # a fixed 100 rays per element (the error then stays about constant).
  python3 bench/mc/interior.py "$OUT/interior.obj"
  for n in 10000 30000 100000 300000 1000000; do
    timed "$OUT/scale_$n" $BIN solve "$OUT/interior.obj" --elements $n --solver mc-gathering \
      --rays $((100 * n)) -q -o "$OUT/scale.json" --stats "$OUT/scale_$n.st.json"
  done
  $PY bench/mc/plot.py scale "$OUT"
  ;;
cornell10k)
  # mc-shooting --tolerance 0.02 at 10,000 elements against the exact solution on that mesh.
  $BIN solve cornell --elements 10000 --solver gauss-seidel --form-factors exact --tolerance 1e-7 \
    -q -o "$OUT/c10k_exact.json" --elements-out "$OUT/c10k_exact.npy" --stats "$OUT/c10k_exact.st.json"
  for solver in mc-shooting mc-gathering; do
    timed "$OUT/c10k_$solver" $BIN solve cornell --elements 10000 --solver $solver --tolerance 0.02 \
      -q -o "$OUT/c10k_$solver.json" --elements-out "$OUT/c10k_$solver.npy" \
      --stats "$OUT/c10k_$solver.st.json"
  done
  $PY bench/mc/plot.py cornell10k "$OUT"
  ;;
cornell1m)
  # One million elements, the whole process (solve + 512 x 512 render), and a 16x-rays run
  # of the same mesh for the per-element error.
  timed "$OUT/c1m_render" $BIN render cornell --elements 1000000 --tolerance 0.05 \
    -o "$OUT/c1m.png" --stats "$OUT/c1m_render.st.json" -q
  timed "$OUT/c1m" $BIN solve cornell --elements 1000000 --tolerance 0.05 \
    -o "$OUT/c1m.json" --elements-out "$OUT/c1m.npy" --stats "$OUT/c1m.st.json" -q
  ;;
cornell1m16x)
  # The 16x-rays run of the same mesh (after cornell1m; long) and the comparison.
  R=$($PY -c "import json;print(json.load(open('$OUT/c1m.st.json'))['rays'])")
  $BIN solve cornell --elements 1000000 --solver mc-gathering --rays $((16 * R)) --seed 99 \
    -o "$OUT/c1m_16x.json" --elements-out "$OUT/c1m_16x.npy" --stats "$OUT/c1m_16x.st.json" -q
  $PY bench/mc/plot.py cornell1m "$OUT"
  ;;
cornell1mfixed)
  # Fixed-ray runs at 1M elements against one 4.9 G-ray reference (16x the largest run; ~21 min),
  # per-element error with the mesh's areas (needs the Python package: scripts/test_python.sh).
  [ -f "$OUT/c1m_ref.npy" ] || $BIN solve cornell --elements 1000000 --solver mc-gathering \
    --rays 4800000000 --seed 99 -q -o "$OUT/c1m_ref.json" --elements-out "$OUT/c1m_ref.npy" \
    --stats "$OUT/c1m_ref.st.json"
  for r in 150000000 250000000 285000000; do
    timed "$OUT/c1m_$r" $BIN solve cornell --elements 1000000 --solver mc-gathering --rays $r \
      --seed 1 -q -o "$OUT/c1m_$r.json" --elements-out "$OUT/c1m_$r.npy" --stats "$OUT/c1m_$r.st.json"
    cat "$OUT/c1m_$r.time"
  done
  target/python-venv/bin/python bench/mc/err_vs_ref.py 1000000 "$OUT/c1m_ref.npy" "$OUT"/c1m_[0-9]*.npy
  ;;
*) echo "unknown part $part"; exit 2;;
esac; done
