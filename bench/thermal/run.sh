#!/usr/bin/env bash
# Issue 12 benchmark: sparse factors and the exchange solve on the 22,176-facet urban block.
#
#   bash bench/thermal/run.sh [OUT_DIR]        # default target/thermal-bench
#
# Builds the release binary, generates the block (bench/thermal/urban_block.py), runs
# `radiosity thermal` on it with sparse factors written as scipy .npz, and prints wall time
# and peak memory (GNU time) with the result's checks and sparse statistics. Extra arguments
# for the run can be given in THERMAL_ARGS (e.g. THERMAL_ARGS="--rays 512"); RADIOSITY_BIN
# runs another binary instead of building the release one (e.g. target/debug/radiosity, which
# `cargo test --workspace` builds with the test profile: opt-level 2, debug assertions on).
set -euo pipefail
cd "$(dirname "$0")/../.."
out=${1:-target/thermal-bench}
mkdir -p "$out"
bin=${RADIOSITY_BIN:-target/release/radiosity}
if [ -z "${RADIOSITY_BIN:-}" ]; then cargo build --release -p radiosity-cli; fi
python3 bench/thermal/urban_block.py "$out"
# shellcheck disable=SC2086
/usr/bin/time -v "$bin" thermal "$out/urban_block.obj" \
  --conditions "$out/bc.json" --max-edge 1 --sparse --quiet \
  --factors-out "$out/factors.npz" --exchange-out "$out/exchange.json" \
  -o "$out/result.json" ${THERMAL_ARGS:-} 2> "$out/time.txt"
grep -E "Elapsed|Maximum resident" "$out/time.txt"
python3 - "$out/result.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
print("solve:", r["solve"])
print("timings:", r["timings"])
print("checks:", {k: v for k, v in r["checks"].items() if k not in ("overfull", "empty")},
      "overfull", len(r["checks"]["overfull"]), "empty", len(r["checks"]["empty"]))
print("sparse:", r["sparse"])
for o in r["objects"]:
    print(f'  {o["name"]:8} A {o["area"]:9.1f} m2  T {o["temperature"]:7.2f} K  '
          f'q {o["heat_flux"]:8.2f} W/m2  Q {o["power"] / 1e3:9.2f} kW')
print("environment:", r["environment"])
PY
