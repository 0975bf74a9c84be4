#!/usr/bin/env python3
"""Checks the demo's outputs: the rig loads (ossify info), the glb validates (when the validator is
installed), and every PNG has its stated size and is not blank. Usage: demo_check.py OSSIFY DIR [NODE_MODULES]"""
import json
import os
import struct
import subprocess
import sys
import zlib

ossify, out = sys.argv[1], sys.argv[2]
node_modules = sys.argv[3] if len(sys.argv) > 3 else ""
failures = []

info = json.loads(subprocess.check_output([ossify, "info", os.path.join(out, "cesium.oss"), "--json"]))
if info["bones"] != 19 or info["frames"] != 59:
    failures.append("cesium.oss: %d bones, %d frames" % (info["bones"], info["frames"]))


def png_pixels(path):
    data = open(path, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", path + ": not a PNG"
    pos, idat, width, height = 8, b"", 0, 0
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            width, height = struct.unpack(">II", body[:8])
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    return width, height, zlib.decompress(idat)


fox = json.loads(subprocess.check_output([ossify, "info", os.path.join(out, "fox.oss"), "--json"]))
if [c["name"] for c in fox["clips"]] != ["Survey", "Walk", "Run"]:
    failures.append("fox.oss: clips %s" % [c["name"] for c in fox["clips"]])

fades = []
for name, size in [("frame_0.png", (640, 480)), ("frame_20.png", (640, 480)), ("frame_40.png", (640, 480)),
                   ("error_20.png", (960, 480)), ("bones_20.png", (960, 480)), ("fox_fade_0.png", (480, 320)),
                   ("fox_fade_50.png", (480, 320)), ("fox_fade_100.png", (480, 320))]:
    w, h, raw = png_pixels(os.path.join(out, name))
    if (w, h) != size:
        failures.append("%s is %dx%d, expected %dx%d" % (name, w, h, size[0], size[1]))
    # Filter bytes aside, a blank image has one colour; the character brings hundreds.
    colours = set()
    stride = 1 + 4 * w
    for y in range(0, h, 4):
        row = raw[y * stride + 1:(y + 1) * stride]
        for x in range(0, 4 * w, 16):
            colours.add(row[x:x + 3])
    if len(colours) < 20:
        failures.append("%s looks blank (%d colours)" % (name, len(colours)))
    if name.startswith("fox_fade"):
        fades.append(raw)
# The crossfade moves: its three points are three different pictures.
if len(fades) == 3 and (fades[0] == fades[1] or fades[1] == fades[2]):
    failures.append("the crossfade's frames are identical")

if node_modules and os.path.isdir(os.path.join(node_modules, "gltf-validator")):
    env = dict(os.environ, NODE_PATH=node_modules)
    here = os.path.dirname(os.path.abspath(__file__))
    r = subprocess.run(["node", os.path.join(here, "interchange", "validate_gltf.js"), os.path.join(out, "cesium.glb")],
                       env=env, capture_output=True, text=True)
    print(r.stdout.strip())
    if r.returncode != 0:
        failures.append("cesium.glb does not validate: " + r.stdout + r.stderr)
else:
    print("note: gltf-validator not installed; the gltf_validator test covers the glb")

for f in failures:
    print("FAIL:", f)
print("demo outputs checked" if not failures else "%d failures" % len(failures))
sys.exit(1 if failures else 0)
