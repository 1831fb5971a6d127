#!/usr/bin/env bash
# A 1M-ray occlusion batch from numpy (scene.occluded) against the Rust bench on the same rays
# (examples/ray_dump.rs, best of 5), alternating RUNS times. Needs the package installed in
# $PY (default: target/python-venv, made by scripts/test_python.sh). BENCHMARKS.md, "Python".
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-target/rays-py}
PY=${PY:-target/python-venv/bin/python}
RUNS=${RUNS:-3}
export RAYON_NUM_THREADS=${RAYON_NUM_THREADS:-2}
cargo build --release -q -p radiosity --example ray_dump
for _ in $(seq "$RUNS"); do
  target/release/examples/ray_dump "$OUT" 1000000 | grep "ours ico"
  "$PY" bench/python_rays.py "$OUT"
done
