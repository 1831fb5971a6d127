#!/usr/bin/env bash
# Side by side: our BVH vs Embree 4 (embreex) on the same triangles and rays.
# Usage: bench/rays/run.sh [N_RAYS]   (from the repository root; default 1,000,000 rays)
set -euo pipefail
N=${1:-1000000}
THREADS=${RAYON_NUM_THREADS:-2}
export RAYON_NUM_THREADS=$THREADS
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
OUT=$ROOT/target/rays
VENV=$ROOT/target/rays-venv
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install -q embreex numpy
fi
cd "$ROOT"
cargo run --release -q -p radiosity --example ray_dump -- "$OUT" "$N"
"$VENV/bin/python" bench/rays/embree_side.py "$OUT" 1
"$VENV/bin/python" bench/rays/embree_side.py "$OUT" "$THREADS"
