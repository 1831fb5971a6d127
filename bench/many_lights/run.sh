#!/usr/bin/env bash
# Many lights: a generated room with 120 small ceiling lights (bench/many_lights/room.py),
# rendered with direct light per pixel visiting every emitting surface (--light-picks 0) and
# picking 8 per pixel sample from the light tree (the default). Prints the render phase of each
# (from --stats) and the images' relative difference.
#   bash bench/many_lights/run.sh [OUT_DIR] [extra render options]
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:-bench/out/many_lights}
shift || true
mkdir -p "$OUT"
EXE=${EXE:-target/release/radiosity}
NICE=${NICE:-nice -n 19}
python3 bench/many_lights/room.py "$OUT/room.obj"
CAM=(--camera-origin 6,1.7,0.4 --camera-target 6,0.9,9 --fov 80)
for picks in 0 8; do
  $NICE /usr/bin/time -f "picks $picks: %e s wall, %U s user + %S s sys CPU, %M KiB peak RSS" \
    "$EXE" render "$OUT/room.obj" --quiet --quality preview --width 256 --height 192 --spp 4 \
    "${CAM[@]}" --light-picks "$picks" -o "$OUT/room_picks$picks.pfm" \
    --stats "$OUT/room_picks$picks.json" "$@"
  python3 -c "import json,sys; s=json.load(open(sys.argv[1])); t=s['timings_s']; print('  picks %s: %d elements, form factors %.2f s, solve %.2f s, render %.2f s, %d shadow rays' % (sys.argv[2], s['elements'], t['form_factors'], t['solve'], t['render'], s['light_shadow_rays']))" "$OUT/room_picks$picks.json" "$picks"
done
python3 - "$OUT" <<'PY'
import struct, sys, math
def pfm(p):
    with open(p, 'rb') as f:
        assert f.readline().strip() == b'PF'
        w, h = map(int, f.readline().split())
        s = float(f.readline())
        n = w * h * 3
        d = struct.unpack(('<' if s < 0 else '>') + 'f' * n, f.read(4 * n))
    return d
a, b = pfm(sys.argv[1] + '/room_picks0.pfm'), pfm(sys.argv[1] + '/room_picks8.pfm')
ma = sum(a) / len(a); mb = sum(b) / len(b)
rms = math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b)) / len(a))
print('image means: every emitter %.5f, light tree %.5f (%+.3f%%); per-value RMS difference %.2f%% of the mean'
      % (ma, mb, 100 * (mb - ma) / ma, 100 * rms / ma))
PY
