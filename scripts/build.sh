#!/usr/bin/env bash
# Configures and builds Ossify. Usage: scripts/build.sh [--sanitize]
# Release goes to build/release, the ASan+UBSan build to build/asan. Prints the build folder last.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
dir="$root/build/release"
flags=(-DCMAKE_BUILD_TYPE=Release)
if [ "${1:-}" = "--sanitize" ]; then
  dir="$root/build/asan"
  flags=(-DCMAKE_BUILD_TYPE=RelWithDebInfo -DOSSIFY_SANITIZE=ON -DOSSIFY_BUILD_BENCH=OFF)
fi
jobs="$(nproc 2>/dev/null || echo 2)"
cmake -S "$root" -B "$dir" "${flags[@]}" >/dev/null
cmake --build "$dir" -j "$jobs" >&2
echo "$dir"
