#!/usr/bin/env bash
# Hierarchical radiosity on RenderPark's benchmark scenes (../shared/scenes/rpk, GPL-3 data:
# read here, never copied into the repository) and on the Cornell box against exact factors.
# Prints wall time and peak memory (GNU time) of each run and the solver's summary line.
# Usage: bash bench/hierarchical/run.sh [path/to/radiosity] [out-dir]
set -euo pipefail
cd "$(dirname "$0")/../.."
BIN=${1:-target/release/radiosity}
OUT=${2:-bench/out/hierarchical}
[ -x "$BIN" ] || cargo build --release -p radiosity-cli
mkdir -p "$OUT"
RPK=../shared/scenes/rpk
CLASSROOM=(--camera-origin 3.5,10.8,1.7 --camera-target 3.5,0,1.0 --camera-up 0,0,1 --fov 75)
HOSPITAL=(--camera-origin 1.75,0.3,1.6 --camera-target 1.75,13,1.0 --camera-up 0,0,1 --fov 80)
run() {
  local name=$1
  shift
  /usr/bin/time -f "$name: %e s wall, %M KiB peak" "$BIN" "$@" 2>&1 |
    grep -E "^(solved|rendered)|s wall, " || echo "$name failed"
}
for scene in classroom hospital; do
  if [ "$scene" = classroom ]; then f=$RPK/classroom.mgf; cam=("${CLASSROOM[@]}"); else
    f=$RPK/hospital/hosp.mgf; cam=("${HOSPITAL[@]}"); fi
  [ -f "$f" ] || { echo "skip $scene: $f not found"; continue; }
  echo "== $scene"
  run "$scene solve preview" solve "$f" --quality preview --solver hierarchical \
    -o "$OUT/$scene-preview.json" --stats "$OUT/$scene-preview-stats.json"
  run "$scene solve converged (RMS change below 1 percent, 50k elements)" solve "$f" --elements 50000 \
    --tolerance 0.01 --solver hierarchical -o "$OUT/$scene-50k.json" \
    --stats "$OUT/$scene-50k-stats.json"
  run "$scene solve converged (RMS change below 1 percent, 200k elements)" solve "$f" --elements 200000 \
    --tolerance 0.01 --solver hierarchical -o "$OUT/$scene-200k.json" \
    --stats "$OUT/$scene-200k-stats.json"
  run "$scene render preview (mesh shading)" render "$f" --quality preview \
    --solver hierarchical --direct mesh "${cam[@]}" -o "$OUT/$scene-preview-mesh.png"
  run "$scene render preview (direct light per pixel)" render "$f" --quality preview \
    --solver hierarchical "${cam[@]}" -o "$OUT/$scene-preview.png"
done
echo "== cornell, 10,000 elements: exact + Gauss-Seidel vs hierarchical"
run "cornell exact" solve cornell --elements 10000 --solver gauss-seidel -o "$OUT/cornell-exact.json"
for t in 0.003 0.001; do
  run "cornell hierarchical tol $t" solve cornell --elements 10000 --solver hierarchical \
    --tolerance $t -o "$OUT/cornell-hr-$t.json"
done
python3 - "$OUT" <<'PY'
import json, sys
out = sys.argv[1]
ref = {o["name"]: o["radiosity"] for o in json.load(open(f"{out}/cornell-exact.json"))["objects"]}
for t in ("0.003", "0.001"):
    got = {o["name"]: o["radiosity"] for o in json.load(open(f"{out}/cornell-hr-{t}.json"))["objects"]}
    worst = max(abs(g - r) / r for n in ref if n != "light" for g, r in zip(got[n], ref[n]))
    walls = max(abs(g - r) / r for n in ref if n not in ("light", "short_block", "tall_block")
                for g, r in zip(got[n], ref[n]))
    print(f"cornell hierarchical tol {t}: worst object channel {100 * worst:.2f}% "
          f"(walls, floor, ceiling {100 * walls:.2f}%) against exact + Gauss-Seidel")
PY
