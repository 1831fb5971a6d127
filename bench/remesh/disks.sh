#!/usr/bin/env bash
# Issue 10's disk case: two 256-gon disks (tests/data/remesh/two_disks.obj) at --max-edge 0.2:
# element count, and the disk-to-disk factor by the exact method and by the hemicube at
# res 512, with wall-clock times. The closed form for the disks is 0.30718 (the 256-gons:
# within 1e-4 of it). Usage: bash bench/remesh/disks.sh [path/to/radiosity]
set -euo pipefail
cd "$(dirname "$0")/../.."
BIN=${1:-target/release/radiosity}
[ -x "$BIN" ] || cargo build --release -p radiosity-cli
OBJ=crates/radiosity/tests/data/remesh/two_disks.obj
for method in exact hemicube; do
  /usr/bin/time -f "$method: %e s wall, %M KiB peak" \
    "$BIN" view-factors "$OBJ" --max-edge 0.2 --form-factors $method --hemicube-res 512 --quiet \
    -o /tmp/disks_$method.json
  python3 -c "import json,sys; d=json.load(open('/tmp/disks_$method.json')); print('$method F(bottom->top) =', d)" | head -c 600; echo
done
"$BIN" view-factors "$OBJ" --max-edge 0.2 --form-factors exact -o /tmp/disks_exact.json 2>&1 | tail -1
