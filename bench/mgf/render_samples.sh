#!/usr/bin/env bash
# Loads and renders the RenderPark sample MGF scenes from ../shared/scenes/mgf at
# --quality preview (only bench/ may read ../shared), printing load statistics and times.
# Usage: bash bench/mgf/render_samples.sh [path/to/radiosity] [out-dir]
set -euo pipefail
cd "$(dirname "$0")/../.."
BIN=${1:-target/release/radiosity}
OUT=${2:-/tmp/mgf_renders}
[ -x "$BIN" ] || cargo build --release -p radiosity-cli
mkdir -p "$OUT"
for f in ../shared/scenes/mgf/*.mgf crates/radiosity/tests/data/mgf/hall.mgf; do
  name=$(basename "$f" .mgf)
  echo "== $name"
  "$BIN" info "$f" 2>&1 | tail -n 12
  /usr/bin/time -f "render $name: %e s wall, %M KiB peak" \
    "$BIN" render "$f" --quality preview -o "$OUT/$name.png" --quiet || echo "render $name failed"
done
