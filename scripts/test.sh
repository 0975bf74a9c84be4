#!/usr/bin/env bash
# README command 2: installs what is missing, builds, and runs the test suite.
# Usage: scripts/test.sh [--sanitize]   (the second form builds and tests under ASan+UBSan)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
dir="$("$root/scripts/build.sh" "$@")"
export OSSIFY_DATA_DIR="${OSSIFY_DATA_DIR:-$root/../shared/data}"
if [ ! -d "$OSSIFY_DATA_DIR" ]; then
  echo "ossify test: no data at $OSSIFY_DATA_DIR; tests that need it will be skipped" >&2
fi
# assimp leaks a little inside itself on files it rejects (tests/lsan_suppressions.txt).
export LSAN_OPTIONS="suppressions=$root/tests/lsan_suppressions.txt${LSAN_OPTIONS:+:$LSAN_OPTIONS}"
cd "$dir"
ctest --output-on-failure -j "$(nproc 2>/dev/null || echo 2)"
