#!/usr/bin/env bash
# Prints the rig-file table: file size by section, ratio, bpvf, erms of the stored file, and the
# vertex-animation baseline (DESIGN.md §5) on the same input. Leaves the 30-bone horse-gallop rig
# at $build/horse-gallop-30.oss for bench_rig_file / bench_runtime (OSSIFY_BENCH_RIG).
# Usage: bench/rig_file_table.sh [build-dir]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-$root/build/release}"
data="$build/data"
bash "$root/scripts/extract_data.sh" "$data" "$root/../shared/data" >/dev/null
ossify="${OSSIFY_BIN:-$build/tools/ossify}"
echo "| dataset | bones | META | VPOS | TRIS | SKIN | SKEL | TRAK | file bytes | ratio | bpvf | erms (file) | erms (float rig) | baseline bytes | baseline ratio | rig vs baseline |"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
run() {
  local name="$1" bones="$2" input="$3"; shift 3
  local out="$build/$name-$bones.oss"
  local enc info
  enc="$("$ossify" encode "$input" "$@" --bones "$bones" -o "$out" --json --quiet)"
  info="$("$ossify" info "$out" --json)"
  python3 -c '
import json,sys
e=json.loads(sys.argv[2]); i=json.loads(sys.argv[3]); s=i["sections"]; b=e["baseline"]
print("| %s | %d | %d | %d | %d | %d | %d | %d | %d | %.1f:1 | %.3f | %.3f | %.3f | %d | %.2f:1 | %.1fx |" % (sys.argv[1], e["bones"],
  s["META"], s["VPOS"], s["TRIS"], s["SKIN"], s["SKEL"], s["TRAK"], e["file_bytes"], e["ratio"], e["bpvf"], e["erms"],
  e["erms_float"], b["bytes"], b["ratio"], b["bytes"] / e["file_bytes"]))' "$name" "$enc" "$info"
}
for b in 10 20 30; do run horse-gallop $b "$data/horse-gallop"; done
run horse-collapse 20 "$data/horse-collapse"
run cat-poses 20 "$data/cat-poses"
run lion-poses 21 "$data/lion-poses"
run CesiumMan 19 "$root/samples/data/CesiumMan.glb"
