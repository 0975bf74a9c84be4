#!/usr/bin/env bash
# Installs the build tree into a scratch prefix, then configures, builds and runs outside projects
# against it with find_package(ossify): the tiny one beside this script, and samples/encode_minimal
# and samples/play (encode the bundled CesiumMan, then play it back).
set -euo pipefail
build="$1"; work="$2"; flags="${3:-}"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
samples="$here/../../samples"
rm -rf "$work"; mkdir -p "$work"
cmake --install "$build" --prefix "$work/prefix" >/dev/null
configure() {
  cmake -S "$1" -B "$2" -DCMAKE_PREFIX_PATH="$work/prefix" -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS="$flags" \
    -DCMAKE_EXE_LINKER_FLAGS="$flags" >/dev/null
  cmake --build "$2" >/dev/null
}
configure "$here" "$work/build"
"$work/build/outside"
configure "$samples/encode_minimal" "$work/encode_minimal"
configure "$samples/play" "$work/play"
"$work/encode_minimal/encode_minimal" "$samples/data/CesiumMan.glb" "$work/cesium.oss" 19 2>/dev/null
"$work/play/play" "$work/cesium.oss" | tail -2
