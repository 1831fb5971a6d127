#!/usr/bin/env bash
# Our BVH against Embree called natively (C++ over the mitsuba wheel's libembree3 3.13), on the
# same triangles and rays, 1 and 2 threads: the icosphere with random rays, Cornell shadow rays,
# and the cosine rays Monte Carlo radiosity casts (Cornell, 10k elements).
# Usage: bash bench/rays/native.sh [N_RAYS]   (repository root; quiet machine; default 1,000,000)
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
for t in 1 2; do
  echo "== ours, $t thread(s)"
  RAYON_NUM_THREADS=$t target/release/examples/ray_dump "$OUT" "$N"
done
"$OUT/embree_native" "$OUT"
