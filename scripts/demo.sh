#!/usr/bin/env bash
# README command 1: installs what is missing, builds, and runs the demo on the bundled sample.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
dir="$("$root/scripts/build.sh")"
ossify="$dir/tools/ossify"
sample="$root/samples/data/CesiumMan.glb"
echo "== ossify info $sample --fps 30" >&2
"$ossify" info "$sample" --fps 30
echo "== ossify encode $sample --fps 30 --bones 19" >&2
"$ossify" encode "$sample" --fps 30 --bones 19
