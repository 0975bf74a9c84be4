#!/usr/bin/env bash
# README command 1: installs what is missing, builds, and runs the whole product on the bundled
# CesiumMan (baked at 30 fps): encode to a rig file, evaluate it on the GPU (llvmpipe without one),
# export glTF plus Maya and Blender scripts, render frames to PNG, and print a short report. Then
# the bundled Fox as a character: its three animations in one rig, and a crossfade from Walk to
# Run rendered at three points.
# Usage: scripts/demo.sh [OUTPUT_DIR]   (default build/demo)
# With OSSIFY_CLI set to a built `ossify`, it skips the install and build (the CTest `demo` does).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ -n "${OSSIFY_CLI:-}" ]; then
  ossify="$OSSIFY_CLI"
else
  "$root/scripts/setup.sh"
  dir="$("$root/scripts/build.sh")"
  ossify="$dir/tools/ossify"
fi
sample="$root/samples/data/CesiumMan.glb"
out="${1:-$root/build/demo}"
mkdir -p "$out"

echo "== encode $sample (30 fps, 19 bones) -> $out/cesium.oss" >&2
"$ossify" encode "$sample" --fps 30 --bones 19 -o "$out/cesium.oss" --json > "$out/encode.json"
echo "== eval on the GPU" >&2
"$ossify" eval "$out/cesium.oss" "$sample" --fps 30 --json > "$out/eval.json"
echo "== export glTF, Maya and Blender" >&2
"$ossify" export "$out/cesium.oss" --gltf "$out/cesium.glb" --maya "$out/cesium_maya.py" --blender "$out/cesium_blender.py"
echo "== render frames 0, 20 and 40" >&2
for k in 0 20 40; do
  "$ossify" render "$out/cesium.oss" --frame "$k" -o "$out/frame_$k.png" --size 640x480 --quiet
done
"$ossify" render "$out/cesium.oss" --frame 20 -o "$out/error_20.png" --size 960x480 --color-by error \
  --input "$sample" --fps 30 --side-by-side --quiet
"$ossify" render "$out/cesium.oss" --frame 20 -o "$out/bones_20.png" --size 960x480 --color-by bone \
  --input "$sample" --fps 30 --side-by-side --quiet

fox="$root/samples/data/Fox.glb"
echo "== the Fox's three clips as one character (24 bones) -> $out/fox.oss" >&2
"$ossify" encode "$fox" --weld --clip all --bones 24 -o "$out/fox.oss" --json --quiet > "$out/fox.json"
"$ossify" export "$out/fox.oss" --gltf "$out/fox.glb"
echo "== render a crossfade from Walk to Run" >&2
for w in 0 50 100; do
  "$ossify" render "$out/fox.oss" --clip Walk --blend Run --weight "$(python3 -c "print($w / 100)")" --frame 8 \
    -o "$out/fox_fade_$w.png" --size 480x320 --quiet
done

python3 - "$out" <<'PY'
import json, os, sys
out = sys.argv[1]
e = json.load(open(os.path.join(out, "encode.json")))
v = json.load(open(os.path.join(out, "eval.json")))
t = e["time_s"]
print("Ossify demo: CesiumMan, %d frames, %d vertices, %d triangles" % (e["frames"], e["vertices"], e["triangles"]))
print("  rig: %d bones (root %d), %d bytes, ratio %.1f:1, %.3f bits per vertex per frame" %
      (e["bones"], e["root"], e["file_bytes"], e["ratio"], e["bpvf"]))
print("  error of the file, played on %s: erms %.4f, kg %.4f, max_err %.4g, rms %.4g" %
      (v["backend"], v["erms"], v["kg"], v["max_err"], v["rms"]))
print("  16-bit vertex animation would take %d bytes (%.2f:1): the rig is %.1fx smaller" %
      (v["baseline"]["bytes"], v["baseline"]["ratio"], v["baseline"]["bytes"] / e["file_bytes"]))
print("  encode times: load %.3f s, clustering %.3f s, skinning %.3f s, refine %.3f s, skeleton %.4f s, write %.3f s, total %.3f s" %
      (t["load"], t["clustering"], t["skinning"], t["refine"], t["skeleton"], t["write"], t["total"]))
f = json.load(open(os.path.join(out, "fox.json")))
print("  the Fox, one rig of %d clips (%s): %d bones, %d bytes, erms %.4f over all %d frames" %
      (len(f["clips"]), ", ".join("%s %d frames erms %.4f" % (c["name"], c["frames"], c["erms"]) for c in f["clips"]),
       f["bones"], f["file_bytes"], f["erms"], f["frames"]))
print("  crossfade Walk -> Run rendered at 0%, 50% and 100%: fox_fade_*.png")
print("  files in %s:" % out)
for name in sorted(os.listdir(out)):
    print("    %-22s %9d bytes" % (name, os.path.getsize(os.path.join(out, name))))
PY
