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
echo "Section cells: bytes stored (bytes without the entropy stage). Baselines: without / with zstd."
echo
echo "| dataset | bones | META | VPOS | TRIS | SKIN | SKEL | TRAK | file bytes | without stage | ratio | bpvf | erms (file) | erms (float rig) | baseline bytes | baseline ratio | baseline + zstd | ratio | rig vs baseline + zstd |"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
run() {
  local name="$1" bones="$2" input="$3"; shift 3
  local out="$build/$name-$bones.oss"
  local enc
  enc="$("$ossify" encode "$input" "$@" --bones "$bones" -o "$out" --json --quiet)"
  python3 -c '
import json,sys
e=json.loads(sys.argv[2]); s=e["sections"]; b=e["baseline"]
cell=lambda t: "%d (%d)" % (s[t]["bytes"], s[t]["without_entropy_stage"])
without=24+16*len(s)+sum(v["without_entropy_stage"] for v in s.values())
print("| %s | %d | %s | %s | %s | %s | %s | %s | %d | %d | %.1f:1 | %.3f | %.3f | %.3f | %d | %.2f:1 | %d | %.2f:1 | %.1fx |" % (sys.argv[1], e["bones"],
  cell("META"), cell("VPOS"), cell("TRIS"), cell("SKIN"), cell("SKEL"), cell("TRAK"), e["file_bytes"], without, e["ratio"], e["bpvf"], e["erms"],
  e["erms_float"], b["bytes"], b["ratio"], b["entropy_stage_bytes"], b["entropy_stage_ratio"], b["entropy_stage_bytes"] / e["file_bytes"]))' "$name" "$enc"
}
for b in 10 20 30; do run horse-gallop $b "$data/horse-gallop"; done
run horse-collapse 20 "$data/horse-collapse"
run cat-poses 20 "$data/cat-poses"
run lion-poses 21 "$data/lion-poses"
run CesiumMan 19 "$root/samples/data/CesiumMan.glb"
