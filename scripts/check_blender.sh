#!/usr/bin/env bash
# Checks the interchange in a real client, Blender (Debian package `blender`, headless): imports the
# glTF export and runs the generated Blender script, plays every clip (one action each), evaluates
# the deformed mesh at several frames of each, and compares with the runtime's reconstruction to
# 1e-4 of the diagonal. When the rig's source is there, it also checks that the source's UVs (every
# triangle corner's) and its base colour image arrive in both. Kept out of CI because the
# Blender package is large. Usage: scripts/check_blender.sh [RIG.oss]  (default: CesiumMan, 19 bones)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
if ! command -v blender >/dev/null; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  echo "ossify check_blender: installing blender" >&2
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends blender python3-numpy >/dev/null
fi
dir="$("$root/scripts/build.sh")"
work="$dir/blender-check"
rm -rf "$work" && mkdir -p "$work"
rig="${1:-}"
if [ -z "$rig" ]; then
  rig="$work/cesium.oss"
  "$dir/tools/ossify" encode "$root/samples/data/CesiumMan.glb" --bones 19 -o "$rig" --quiet
fi
"$dir/tools/ossify" export "$rig" --gltf "$work/rig.glb" --blender "$work/rig_blender.py" --pc2 "$work/reference.pc2"
fps="$("$dir/tools/ossify" info "$rig" --json | python3 -c 'import json,sys; print(json.load(sys.stdin)["fps"])')"
clips="$("$dir/tools/ossify" info "$rig" --json | python3 -c 'import json,sys; print(json.dumps(json.load(sys.stdin)["clips"]))')"
# When the rig carries its source's look, both imports must bring its UVs and base colour image.
look=""
if [ "$("$dir/tools/ossify" info "$rig" --json | python3 -c 'import json,sys; s=json.load(sys.stdin)["source"]; print(1 if s and s["unchanged"] else 0)')" = 1 ]; then
  look="$work/rig_blender.py"
fi
status=0
for mode in gltf script; do
  file="$work/rig.glb"; [ "$mode" = script ] && file="$work/rig_blender.py"
  blender -b --factory-startup --python-exit-code 1 --python "$root/tests/interchange/blender_check.py" -- \
    "$mode" "$file" "$work/reference.pc2" 1e-4 "$fps" "$clips" ${look:+"$look"} 2>&1 | grep -E "ossify blender check|Error|error" || status=1
  [ "${PIPESTATUS[0]}" -eq 0 ] || status=1
done
exit $status
