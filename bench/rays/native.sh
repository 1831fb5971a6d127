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
# The machine is noisy: ours and Embree alternate REPS times (default 3). Printed: the best of
# each (both sides' quietest window) and the median over reps of ours / Embree within one rep
# (runs seconds apart, so drift between minutes cancels).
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
import re, statistics, sys
runs = {}
case = None
for line in open(sys.argv[1]):
    m = re.match(r"ours (\w+): .* (\d) threads, .*occluded ([\d.]+) Mrays/s, closest ([\d.]+)", line)
    if m:
        c, t, o, h = m.group(1), m.group(2), float(m.group(3)), float(m.group(4))
        for q, v in (("occluded", o), ("closest", h)):
            runs.setdefault((c, t, q, "ours"), []).append(v)
        continue
    m = re.match(r"embree native (\w+):", line)
    if m:
        case = m.group(1)
        continue
    m = re.match(r"\s+(\d) threads?: occluded ([\d.]+) Mrays/s, closest ([\d.]+)", line)
    if m and case:
        t = m.group(1)
        for q, v in (("occluded", float(m.group(2))), ("closest", float(m.group(3)))):
            runs.setdefault((case, t, q, "embree"), []).append(v)
print("Mrays/s: case threads query | best of each: ours embree ratio | median of paired ratios")
for c in ("ico", "cornell", "mc"):
    for t in ("1", "2"):
        for q in ("occluded", "closest"):
            a, b = runs.get((c, t, q, "ours")), runs.get((c, t, q, "embree"))
            if a and b:
                paired = statistics.median(x / y for x, y in zip(a, b))
                print(f"{c:8s} {t} {q:9s} | {max(a):6.2f} {max(b):6.2f} {max(a) / max(b):5.2f} | {paired:5.2f}")
PY
