#!/usr/bin/env bash
# Checks the glTF export in three.js in headless Chromium (Debian's `chromium`, npm `three`): loads
# the glb with GLTFLoader, plays each of its animations (one per clip), screenshots a frame of each,
# and checks that the character is visible in every one (no frame is blank). Kept out of CI: it
# installs Chromium. Figures go in the notes.
# Usage: scripts/check_threejs.sh [RIG.oss]   (default: CesiumMan, 19 bones)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
if ! command -v chromium >/dev/null; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  echo "ossify check_threejs: installing chromium" >&2
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends chromium >/dev/null
fi
dir="$("$root/scripts/build.sh")"
work="$dir/threejs-check"
mkdir -p "$work"
cp "$root/tests/interchange/threejs/index.html" "$root/tests/interchange/threejs/compare.html" "$work/"
[ -d "$work/node_modules/three" ] || npm install --prefix "$work" --silent --no-audit --no-fund three@0.160.0 >/dev/null
rig="${1:-}"
if [ -z "$rig" ]; then
  rig="$work/cesium.oss"
  "$dir/tools/ossify" encode "$root/samples/data/CesiumMan.glb" --bones 19 -o "$rig" --quiet
fi
"$dir/tools/ossify" export "$rig" --gltf "$work/rig.glb"
port=$((20000 + RANDOM % 20000))
(cd "$work" && exec python3 -m http.server "$port" --bind 127.0.0.1 >/dev/null 2>&1) &
server=$!
trap 'kill $server 2>/dev/null || true' EXIT
sleep 1
clips="$("$dir/tools/ossify" info "$rig" --json | python3 -c 'import json,sys; print(len(json.load(sys.stdin)["clips"]))')"
for clip in $(seq 0 $((clips - 1))); do
rm -f "$work/frame.png"
chromium --headless=new --no-sandbox --disable-gpu-sandbox --use-angle=swiftshader --enable-unsafe-swiftshader \
  --window-size=640,480 --virtual-time-budget=10000 --screenshot="$work/frame.png" \
  "http://127.0.0.1:$port/index.html?t=0.8&clip=$clip" >/dev/null 2>&1 || true
[ -f "$work/frame.png" ] || { echo "ossify check_threejs: chromium wrote no screenshot" >&2; exit 1; }
python3 - "$work/frame.png" "$clip" <<'PY'
import struct, sys, zlib
data = open(sys.argv[1], "rb").read()
pos, idat, w, h, ctype = 8, b"", 0, 0, 0
while pos < len(data):
    n, kind = struct.unpack(">I4s", data[pos:pos + 8]); body = data[pos + 8:pos + 8 + n]
    if kind == b"IHDR": w, h, _, ctype = struct.unpack(">IIBB", body[:10])
    elif kind == b"IDAT": idat += body
    pos += 12 + n
bpp = 4 if ctype == 6 else 3
raw = zlib.decompress(idat)
stride = 1 + bpp * w
# Undo the PNG row filters to count pixels that differ from the background.
prev = bytearray(stride - 1); lit = 0
for y in range(h):
    f = raw[y * stride]; row = bytearray(raw[y * stride + 1:(y + 1) * stride])
    for x in range(len(row)):
        a = row[x - bpp] if x >= bpp else 0; b = prev[x]; c = prev[x - bpp] if x >= bpp else 0
        if f == 1: row[x] = (row[x] + a) & 255
        elif f == 2: row[x] = (row[x] + b) & 255
        elif f == 3: row[x] = (row[x] + (a + b) // 2) & 255
        elif f == 4:
            p = a + b - c; pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
            row[x] = (row[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
    for x in range(0, len(row), bpp):
        if abs(row[x] - 0x1e) + abs(row[x + 1] - 0x1e) + abs(row[x + 2] - 0x24) > 30: lit += 1
    prev = row
share = lit / float(w * h)
print("ossify check_threejs: clip %s: %dx%d screenshot, %.1f%% of the pixels show the character" % (sys.argv[2], w, h, 100 * share))
sys.exit(0 if share > 0.01 else 1)
PY
done

# The look: the source and its export at the same frame and camera, with their own materials.
# The export with the source's look must match it (mean absolute difference on the character under
# 2% of full scale, outside the silhouette's 1-pixel edge); the bare export must not.
if [ -z "${1:-}" ]; then
  cp "$root/samples/data/CesiumMan.glb" "$work/source.glb"
  "$dir/tools/ossify" export "$rig" --gltf "$work/look.glb"
  "$dir/tools/ossify" export "$rig" --gltf "$work/bare.glb" --bare
  for which in source look bare; do
    rm -f "$work/$which.png"
    show=b; [ "$which" = source ] && show=a
    b="$which"; [ "$which" = source ] && b=look
    chromium --headless=new --no-sandbox --disable-gpu-sandbox --use-angle=swiftshader --enable-unsafe-swiftshader \
      --window-size=640,480 --virtual-time-budget=10000 --screenshot="$work/$which.png" \
      "http://127.0.0.1:$port/compare.html?a=source.glb&b=$b.glb&show=$show&t=0.8" >/dev/null 2>&1 || true
    [ -f "$work/$which.png" ] || { echo "ossify check_threejs: chromium wrote no screenshot of $which" >&2; exit 1; }
  done
  echo -n "ossify check_threejs: source against the export with its look: "
  python3 "$root/tests/interchange/compare_png.py" "$work/source.png" "$work/look.png" 0.02
  echo -n "ossify check_threejs: source against the bare export: "
  if python3 "$root/tests/interchange/compare_png.py" "$work/source.png" "$work/bare.png" 0.02; then
    echo "ossify check_threejs: the bare export matched the source; the comparison cannot tell looks apart" >&2
    exit 1
  fi
fi
