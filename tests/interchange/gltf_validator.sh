#!/usr/bin/env bash
# Runs the Khronos glTF validator (npm package gltf-validator, under the machine's Node) on glTF
# exports of CesiumMan (with its source's look and bare), the Fox, a textured OBJ sequence, two
# FBX/Collada fixtures and
# horse-gallop rigs: 0 errors and 0 warnings. Exit 77 (CTest skip) when
# Node or the package cannot be had, saying why.
# Usage: gltf_validator.sh OSSIFY_CLI SCRATCH_DIR SOURCE_DIR EXTRACTED_DATA_DIR
set -euo pipefail
cli="$1" scratch="$2" src="$3" data="$4"
command -v node >/dev/null && command -v npm >/dev/null || { echo "skip: no node/npm on this machine"; exit 77; }
tools="$scratch/node"
if [ ! -d "$tools/node_modules/gltf-validator" ]; then
  mkdir -p "$tools"
  npm install --prefix "$tools" --no-audit --no-fund --silent gltf-validator@2.0.0-dev.3.10 >/dev/null 2>&1 ||
    { echo "skip: npm could not install gltf-validator (offline?)"; exit 77; }
fi
work="$scratch/exports"
rm -rf "$work" && mkdir -p "$work"
"$cli" encode "$src/samples/data/CesiumMan.glb" --bones 19 --refine 10 -o "$work/cesium.oss" --quiet
"$cli" export "$work/cesium.oss" --gltf "$work/cesium.glb"
"$cli" export "$work/cesium.oss" --gltf "$work/cesium.gltf"
# A character of two clips (the one animation given twice): two named glTF animations.
"$cli" encode "$src/samples/data/CesiumMan.glb" "$src/samples/data/CesiumMan.glb" --bones 19 --refine 5 -o "$work/two.oss" --quiet
"$cli" export "$work/two.oss" --gltf "$work/two.glb"
# The bare mesh beside the source's look (the default, above).
"$cli" export "$work/cesium.oss" --gltf "$work/cesium-bare.glb" --bare
files=("$work/cesium.glb" "$work/cesium.gltf" "$work/two.glb" "$work/cesium-bare.glb")
# An OBJ sequence with texture coordinates, normals and two materials, one with a PNG texture.
mkdir -p "$work/objseq"
python3 - "$work/objseq" <<'PY'
import struct, sys, zlib
d = sys.argv[1]
raw = b"".join(b"\x00" + bytes((200, 40, 30)) * 4 for _ in range(4))
chunk = lambda t, b: struct.pack(">I", len(b)) + t + b + struct.pack(">I", zlib.crc32(t + b))
open(d + "/paint.png", "wb").write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 4, 4, 8, 2, 0, 0, 0)) +
                                  chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))
open(d + "/look.mtl", "w").write("newmtl painted\nKd 0.8 0.7 0.6\nmap_Kd paint.png\nnewmtl plain\nKd 0.1 0.2 0.3\nd 0.5\n")
for k in range(3):
    z = 0.2 * k
    open(d + "/frame_%d.obj" % k, "w").write(
        "mtllib look.mtl\n" + "".join("v %g %g %g\n" % (x, y, z * x) for x, y in ((0, 0), (1, 0), (1, 1), (0, 1), (2, 0.5))) +
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 0.5 0.25\nvn 0 0 1\nvn 0 1 0\n"
        "usemtl painted\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\nusemtl plain\nf 3/5/2 2/2/2 5/4/2\n")
PY
"$cli" encode "$work/objseq" --bones 2 --refine 5 -o "$work/objseq.oss" --quiet
"$cli" export "$work/objseq.oss" --gltf "$work/objseq.glb"
files+=("$work/objseq.glb")
# FBX and Collada from Debian's assimp-testmodels, with their own look.
for fixture in FBX/animation_with_skeleton.fbx Collada/box_nested_animation.dae; do
  path="/usr/share/assimp/models/$fixture"
  [ -f "$path" ] || continue
  name="$(basename "$fixture" | tr . -)"
  "$cli" encode "$path" --bones 8 --refine 5 -o "$work/$name.oss" --quiet
  "$cli" export "$work/$name.oss" --gltf "$work/$name.glb"
  files+=("$work/$name.glb")
done
fox="${OSSIFY_DATA_DIR:-$src/../shared/data}/gltf-Fox/Fox.glb"
if [ -f "$fox" ]; then
  "$cli" encode "$fox" --weld --clip all --bones 24 --refine 5 -o "$work/fox.oss" --quiet
  "$cli" export "$work/fox.oss" --gltf "$work/fox.glb"
  files+=("$work/fox.glb")
fi
if [ -d "$data/horse-gallop" ]; then
  "$cli" encode "$data/horse-gallop" --bones 30 --refine 5 -o "$work/horse.oss" --quiet
  "$cli" export "$work/horse.oss" --gltf "$work/horse.glb"
  files+=("$work/horse.glb")
elif [ -n "${OSSIFY_REQUIRE_DATA:-}" ] && [ "${OSSIFY_REQUIRE_DATA}" != 0 ]; then
  echo "horse-gallop not extracted under $data and OSSIFY_REQUIRE_DATA is set" >&2
  exit 1
else
  echo "note: horse-gallop not extracted under $data; validating CesiumMan only"
fi
NODE_PATH="$tools/node_modules" node "$src/tests/interchange/validate_gltf.js" "${files[@]}"
