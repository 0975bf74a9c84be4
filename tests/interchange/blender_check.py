# Runs inside Blender (blender -b --factory-startup --python-exit-code 1 --python THIS -- ARGS):
# loads an Ossify export, plays every clip (each an action), evaluates the deformed mesh at several
# frames of each and compares it with the runtime's reconstruction (a PC2 of every frame, written by
# `ossify export --pc2`). Exits 1 past the tolerance.
# ARGS: MODE (gltf | script) FILE REFERENCE.pc2 TOLERANCE_OVER_DIAGONAL FPS CLIPS_JSON [LOOK_SCRIPT]
# CLIPS_JSON: the rig's clips as `ossify info --json` lists them.
# LOOK_SCRIPT: a Blender script exported with the source's look; its DATA["look"] holds the UV of
# every triangle corner, and the mesh's UVs (as a multiset, to 1e-4) and its base colour image
# (an image texture of non-zero size feeding the material's base colour, when the source has one)
# must arrive.
import json
import struct
import sys

import bpy

argv = sys.argv[sys.argv.index("--") + 1:]
mode, path, reference, tolerance, fps = argv[0], argv[1], argv[2], float(argv[3]), float(argv[4])
clips = json.loads(argv[5])

with open(reference, "rb") as f:
    header = f.read(32)
    magic, version, points, start, rate, samples = struct.unpack("<12siiffi", header)
    data = f.read()
frames = [struct.unpack_from("<%df" % (3 * points), data, 12 * points * k) for k in range(samples)]
rest_lo = [min(frames[0][c::3]) for c in range(3)]
rest_hi = [max(frames[0][c::3]) for c in range(3)]

bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
if mode == "gltf":
    # Debian's Blender 3.4 glTF importer still uses numpy.bool, which Debian's numpy 1.24 removed;
    # restore the alias for the importer (a harness workaround, nothing to do with the file).
    import numpy
    if not hasattr(numpy, "bool"):
        numpy.bool = bool
    # The importer turns key times into frames at the scene's rate: the rig's fps makes key k frame k.
    scene.render.fps = max(1, round(fps))
    scene.render.fps_base = scene.render.fps / fps
    bpy.ops.import_scene.gltf(filepath=path)
else:
    namespace = {"__name__": "ossify_rig"}
    exec(compile(open(path).read(), path, "exec"), namespace)
    namespace["build"]()

meshes = [o for o in scene.objects if o.type == "MESH"]
assert len(meshes) == 1, "expected one mesh, found %d" % len(meshes)
obj = meshes[0]
armatures = [o for o in scene.objects if o.type == "ARMATURE"]
assert armatures and armatures[0].animation_data, "no animated armature"
rig = armatures[0]


def action_of(name):
    # The generated script names each action after its clip; the glTF importer after its animation,
    # with a suffix when an action of that name exists.
    for a in bpy.data.actions:
        if a.name == name:
            return a
    for a in bpy.data.actions:
        if a.name.startswith(name):
            return a
    return None


diag = sum((h - l) ** 2 for h, l in zip(rest_hi, rest_lo)) ** 0.5  # of frame 0, close to the rest
worst = 0.0
for clip in clips:
    action = action_of(clip["name"])
    assert action is not None, "no action for clip %s (actions: %s)" % (clip["name"], [a.name for a in bpy.data.actions])
    rig.animation_data.action = action
    first = int(round(action.frame_range[0]))
    n = clip["frames"]
    checked = sorted(set([0, n // 3, n // 2, n - 1]))
    clip_worst = 0.0
    for k in checked:
        scene.frame_set(first + k)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        evaluated = obj.evaluated_get(depsgraph)
        mesh = evaluated.to_mesh()
        assert len(mesh.vertices) == points, "Blender has %d vertices, the rig %d" % (len(mesh.vertices), points)
        ref = frames[clip["first_frame"] + k]
        for i, v in enumerate(mesh.vertices):
            p = obj.matrix_world @ v.co
            if mode == "gltf":  # the importer turns glTF's +Y up into Blender's +Z up
                p = (p[0], p[2], -p[1])
            d = max(abs(p[0] - ref[3 * i]), abs(p[1] - ref[3 * i + 1]), abs(p[2] - ref[3 * i + 2]))
            clip_worst = max(clip_worst, d)
        evaluated.to_mesh_clear()
    print("ossify blender check: %s %s: clip %s (action %s): worst %.3g over frames %s (%.3g of the diagonal, tolerance %.3g)"
          % (mode, path, clip["name"], action.name, clip_worst, checked, clip_worst / diag, tolerance))
    worst = max(worst, clip_worst)

look_ok = True
if len(argv) > 6:
    text = open(argv[6]).read()
    begin, end = "DATA = json.loads(r\'\'\'", "\'\'\')\n# --- ossify data end ---"
    look = json.loads(text[text.index(begin) + len(begin):text.index(end)])["look"]
    key = lambda uv: (round(uv[0], 3), round(uv[1], 3), uv[0], uv[1])
    expected = sorted(((look["uvs"][2 * n], look["uvs"][2 * n + 1]) for n in range(len(look["uvs"]) // 2)), key=key)
    layer = obj.data.uv_layers.active
    got = sorted(((d.uv[0], d.uv[1]) for d in layer.data), key=key) if layer else []
    uv_worst = max((max(abs(a[0] - b[0]), abs(a[1] - b[1])) for a, b in zip(expected, got)), default=1.0)
    uvs_ok = len(got) == len(expected) and uv_worst <= 1e-4
    images = []
    for slot in obj.material_slots:
        tree = slot.material.node_tree if slot.material and slot.material.use_nodes else None
        for node in (tree.nodes if tree else []):
            if node.type == "TEX_IMAGE" and node.image and node.image.size[0] > 0 and any(
                    link.to_socket.name == "Base Color" for link in node.outputs["Color"].links):
                images.append("%s %dx%d" % (node.image.name, node.image.size[0], node.image.size[1]))
    needs_image = any(m["image"] >= 0 for m in look["materials"])
    look_ok = uvs_ok and (bool(images) or not needs_image)
    print("ossify blender check: %s %s: look: %d corner UVs (worst %.3g against the source's), base colour image %s"
          % (mode, path, len(got), uv_worst, ", ".join(images) or ("missing" if needs_image else "none in the source")))
sys.exit(0 if worst <= tolerance * diag and look_ok else 1)
