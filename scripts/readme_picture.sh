#!/usr/bin/env bash
# Makes the README's picture, docs/cesium_rig.png: the demo's rig of the bundled CesiumMan at frame
# 20 in its bone colours with its skeleton (left) beside the input's frame (right).
# Usage: scripts/readme_picture.sh   (runs scripts/demo.sh into build/demo first)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/demo.sh" "$root/build/demo" >/dev/null
cp "$root/build/demo/bones_20.png" "$root/docs/cesium_rig.png"
echo "wrote $root/docs/cesium_rig.png"
