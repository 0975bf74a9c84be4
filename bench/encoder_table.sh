#!/usr/bin/env bash
# Prints the results table (encoder figures, the stored file's size and error, the baseline) on the datasets of OSSIFY_DATA_DIR (extracted into
# build/release/data by the test fixture). Usage: bench/encoder_table.sh [build-dir] [encode flags...]
# (for example --thorough)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-$root/build/release}"
shift || true
extra=("$@")
data="$build/data"
bash "$root/scripts/extract_data.sh" "$data" "$root/../shared/data" >/dev/null
ossify="$build/tools/ossify"
mkdir -p "$build/tables"
echo "| dataset | frames | vertices | bones | erms (file) | erms (float rig) | erms (paper pipeline) | Dem Bones noreg erms (s) | Le SSD affine erms | kg | max_err | ratio | bpvf | baseline ratio | clustering s | skinning s | refine s | reseed s | skeleton s | total s |"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
run() {
  local name="$1" bones="$2"; shift 2
  "$ossify" encode "$@" "${extra[@]}" --bones "$bones" -o "$build/tables/$name-$bones.oss" --json --quiet | python3 -c '
import json,sys
# Peers measured on this machine (../shared/data/README.md): Dem Bones noreg (erms, fit seconds), Le SSD.
peers={("horse-gallop",10):("4.15 (10)","2.83"),("horse-gallop",20):("1.89 (15)","1.40"),("horse-gallop",30):("1.35 (19)","0.88"),
       ("horse-collapse",10):("3.57 (12)","2.30"),("horse-collapse",20):("2.25 (10)","1.60"),
       ("cat-poses",10):("4.63 (14)","3.51"),("cat-poses",15):("3.39 (16)","2.36"),("cat-poses",20):("2.58 (9)","1.73"),("cat-poses",25):("1.92 (27)","1.32"),
       ("lion-poses",10):("4.93 (4)","3.17"),("lion-poses",21):("2.58 (6)","1.66"),
       ("pcow",10):("4.954 (3.3)","3.48"),("pcow",24):("2.321 (7.0)","1.57"),("pdance",10):("2.029 (5.0)","2.23"),
       ("pdance",24):("0.546 (22.6)","0.65"),("crane",40):("1.266 (32.6)","-")}
r=json.load(sys.stdin); t=r["time_s"]; dem,le=peers.get((sys.argv[1],r["bones"]),("-","-"))
print("| %s | %d | %d | %d | %.3f | %.3f | %.3f | %s | %s | %.3f | %.4g | %.1f:1 | %.3f | %.2f:1 | %.3f | %.3f | %.3f | %.3f | %.4f | %.3f |" % (sys.argv[1], r["frames"], r["vertices"], r["bones"], r["erms"], r["erms_float"], r["erms_paper"], dem, le, r["kg"], r["max_err"], r["ratio"], r["bpvf"], r["baseline"]["ratio"], t["clustering"], t["skinning"], t["refine"], t["reseed"], t["skeleton"], t["total"]))' "$name"
}
for b in 10 20 30; do run horse-gallop $b "$data/horse-gallop"; done
for b in 10 20; do run horse-collapse $b "$data/horse-collapse"; done
for b in 10 15 20 25; do run cat-poses $b "$data/cat-poses"; done
for b in 10 21; do run lion-poses $b "$data/lion-poses"; done
for b in 10 24; do run pcow $b "$data/pcow"; done
for b in 10 24; do run pdance $b "$data/pdance"; done
run crane 40 "$data/crane"
run cheburashka 11 "$data/cheburashka-gt/poses" --rest "$data/cheburashka-gt/cheburashka.obj"
run CesiumMan 19 "$root/samples/data/CesiumMan.glb"
