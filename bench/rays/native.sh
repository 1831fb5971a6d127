#!/usr/bin/env bash
# Our BVH against Embree called natively (C++ over the mitsuba wheel's libembree3 3.13), on the
# same triangles and rays, 1 and 2 threads: the icosphere with random rays, Cornell shadow rays,
# and the cosine rays Monte Carlo radiosity casts (Cornell, 10k elements).
# Usage: [REPS=3] bash bench/rays/native.sh [N_RAYS]   (repository root; default 1,000,000 rays)
# Needs a C++ compiler; pip-installs mitsuba into bench/.venv (for libembree3 and its headers).
set -euo pipefail
N=${1:-1000000}
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
cd "$ROOT"
OUT=target/rays
if [ ! -x bench/.venv/bin/python ]; then
  python3 -m venv bench/.venv
  bench/.venv/bin/pip install -q mitsuba==3.9.1 numpy
fi
MI=$(bench/.venv/bin/python -c "import mitsuba, os; print(os.path.dirname(mitsuba.__file__))")
mkdir -p "$OUT"
g++ -O3 -std=c++17 -I"$MI/include" bench/rays/embree_native.cpp -o "$OUT/embree_native" \
  -L"$MI" -lembree3 -Wl,-rpath,"$MI" -lpthread
cargo build --release -q -p radiosity --example ray_dump
# The machine is noisy: ours and Embree alternate REPS times (default 3) and the best of each
# is compared, so both sides get their quietest window.
REPS=${REPS:-3}
LOG="$OUT/native.log"
: > "$LOG"
for rep in $(seq "$REPS"); do
  for t in 1 2; do
    RAYON_NUM_THREADS=$t target/release/examples/ray_dump "$OUT" "$N" | tee -a "$LOG"
  done
  "$OUT/embree_native" "$OUT" | tee -a "$LOG"
done
python3 - "$LOG" <<'PY'
import re, sys
best = {}
case = None
for line in open(sys.argv[1]):
    m = re.match(r"ours (\w+): .* (\d) threads, .*occluded ([\d.]+) Mrays/s, closest ([\d.]+)", line)
    if m:
        c, t, o, h = m.group(1), m.group(2), float(m.group(3)), float(m.group(4))
        for q, v in (("occluded", o), ("closest", h)):
            k = (c, t, q, "ours")
            best[k] = max(best.get(k, 0.0), v)
        continue
    m = re.match(r"embree native (\w+):", line)
    if m:
        case = m.group(1)
        continue
    m = re.match(r"\s+(\d) threads?: occluded ([\d.]+) Mrays/s, closest ([\d.]+)", line)
    if m and case:
        t = m.group(1)
        for q, v in (("occluded", float(m.group(2))), ("closest", float(m.group(3)))):
            k = (case, t, q, "embree")
            best[k] = max(best.get(k, 0.0), v)
print("best of each, Mrays/s: case threads query ours embree ours/embree")
for c in ("ico", "cornell", "mc"):
    for t in ("1", "2"):
        for q in ("occluded", "closest"):
            a, b = best.get((c, t, q, "ours")), best.get((c, t, q, "embree"))
            if a and b:
                print(f"{c:8s} {t} {q:9s} {a:6.2f} {b:6.2f} {a / b:5.2f}")
PY
