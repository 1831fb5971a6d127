#!/usr/bin/env bash
# Every speed bar of the issues, one after another, in one run (for BENCHMARKS.md).
# Usage: bash bench/bars.sh [OUT_DIR]     (from the repository root; quiet machine, 2 threads)
# Needs: a release build (cargo build --release -p radiosity-cli). The Mitsuba comparisons need
# bench/mitsuba/setup.sh and reference.py run first; they are skipped when the reference is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-target/bars}
mkdir -p "$OUT"
BIN=target/release/radiosity
T="--threads 2"
SCENE=${SCENE:-../shared/scenes/cornell-box/cornell_box_pcg_mm_ceiling_hole.obj}

run() { # name, then the radiosity arguments
  local name=$1; shift
  "$BIN" "$@" $T --quiet --stats "$OUT/$name.json"
  python3 - "$OUT/$name.json" "$name" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
t = s["timings_s"]
print(f"{sys.argv[2]:<28} total {s['total_s']:7.2f} s  form_factors {t['form_factors']:6.2f}  "
      f"solve {t['solve']:6.2f}  render {t['render']:5.2f}  elements {s['elements']}  "
      f"{s['solver']} {s['iterations']} steps, residual {s['residual']:.1e}")
EOF
}

echo "== machine: $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%FT%TZ)"
run default_render render -o "$OUT/cornell.png"
run default_render_2 render -o "$OUT/cornell.png"
run exact_10k render --elements 10000 --form-factors exact -o "$OUT/c10k.png" --direct mesh
run hemicube_10k render --elements 10000 --form-factors hemicube --hemicube-res 128 -o "$OUT/h10k.png" --direct mesh
for n in 1000 4000 10000; do
  run "pr_hemicube_$n" render --elements $n --form-factors hemicube --solver southwell \
    --tolerance 0.01 -o "$OUT/pr$n.png" --direct mesh
done
# The hemicube's error on the same mesh: object radiosity against the exact matrix (issue 4).
"$BIN" solve --elements 10000 --form-factors exact --tolerance 1e-6 $T -q -o "$OUT/obj_exact.json"
"$BIN" solve --elements 10000 --form-factors hemicube --tolerance 1e-6 $T -q -o "$OUT/obj_hemi_gs.json"
"$BIN" solve --elements 10000 --form-factors hemicube --solver southwell --tolerance 0.01 $T -q \
  -o "$OUT/obj_hemi_pr.json"
python3 - "$OUT" <<'EOF'
import json, sys
d = sys.argv[1]
load = lambda n: {o["name"]: o["radiosity"] for o in json.load(open(f"{d}/{n}.json"))["objects"]}
ex = load("obj_exact")
for name in ("obj_hemi_gs", "obj_hemi_pr"):
    got = load(name)
    worst = max((abs(sum(got[k]) - sum(v)) / sum(v), k) for k, v in ex.items() if k != "light")
    print(f"{name:<12} vs exact (10k elements, object radiosity summed over RGB): worst "
          f"{100 * worst[0]:.2f}% ({worst[1]})")
EOF
if [ -f bench/out/mitsuba/cornell_128.npy ]; then
  python3 bench/mitsuba/compare.py --scene "$SCENE" --quality default
  python3 bench/mitsuba/radiosity_time_to_error.py "$SCENE" --mitsuba
fi
python3 bench/pyviewfactor/cube.py 20 || echo "pyviewfactor missing: pip install 'pyviewfactor==1.1.*'"
RAYON_NUM_THREADS=2 bash bench/rays/run.sh 1000000
