#include "ossify/formats/dcc_scripts.h"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <vector>

#include "ossify/formats/atomic_file.h"
#include "ossify/formats/rig_file.h"
#include "ossify/formats/rig_pose.h"
#include "ossify/formats/source_look.h"
#include "ossify/formats/utf8_text.h"

namespace ossify {
namespace {

void num(std::string& s, double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.9g", std::isfinite(v) ? v : 0.0);
  s += b;
}

template <class T>
void array(std::string& s, const std::vector<T>& v) {
  s += '[';
  for (size_t n = 0; n < v.size(); ++n) {
    if (n) s += ',';
    num(s, double(v[n]));
  }
  s += ']';
}

// A JSON string of `v` in printable ASCII only: every other code point, and the single quote, as
// \uXXXX (a surrogate pair past U+FFFF), bytes that are not UTF-8 as U+FFFD. The JSON sits in a
// raw triple-quoted Python string, which a name holding three single quotes would otherwise end:
// a rig file's names are arbitrary bytes, and the rest of such a name would run as Python in Maya
// or Blender.
void string_literal(std::string& s, const std::string& v) {
  auto escape = [&](uint32_t unit) {
    char b[16];
    std::snprintf(b, sizeof b, "\\u%04x", unsigned(unit));
    s += b;
  };
  s += '"';
  for (size_t at = 0; at < v.size();) {
    const uint32_t cp = next_code_point(v, at);
    if (cp == '"' || cp == '\\') {
      s += '\\', s += char(cp);
    } else if (cp >= 0x20 && cp < 0x7F && cp != '\'') {
      s += char(cp);
    } else if (cp > 0xFFFF) {
      escape(0xD800 + ((cp - 0x10000) >> 10));
      escape(0xDC00 + ((cp - 0x10000) & 0x3FF));
    } else {
      escape(cp);
    }
  }
  s += '"';
}

constexpr const char* kBegin = "# --- ossify data begin ---\n";
constexpr const char* kEnd = "# --- ossify data end ---\n";

std::string data_block(const Rig& rig, const std::string& look) {
  // Raw triple-quoted: the JSON holds no single quote that could end it early (string_literal
  // escapes it), and a raw string keeps the JSON's backslash escapes for json.loads.
  return std::string(kBegin) + "DATA = json.loads(r'''" + rig_json(rig, look) + "''')\n" + kEnd;
}

std::string base64(const std::vector<uint8_t>& b) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((b.size() + 2) / 3 * 4);
  for (size_t n = 0; n < b.size(); n += 3) {
    const uint32_t v = uint32_t(b[n]) << 16 | (n + 1 < b.size() ? uint32_t(b[n + 1]) << 8 : 0u) |
                       (n + 2 < b.size() ? uint32_t(b[n + 2]) : 0u);
    out += k[(v >> 18) & 63];
    out += k[(v >> 12) & 63];
    out += n + 1 < b.size() ? k[(v >> 6) & 63] : '=';
    out += n + 2 < b.size() ? k[v & 63] : '=';
  }
  return out;
}

}  // namespace

Result<std::string> look_json(const Rig& rig, const SourceLook& look) {
  auto matched = match_rig_triangles(look, rig);
  if (!matched) return matched.error();
  const size_t T = rig.triangle_count();
  std::string s = "{\"source\":";
  string_literal(s, look.path);
  if (!look.uvs.empty()) {
    std::vector<float> uvs(6 * T);
    for (size_t n = 0; n < 3 * T; ++n) {
      const size_t v = matched->corners[n];
      uvs[2 * n] = look.uvs[2 * v], uvs[2 * n + 1] = 1.0f - look.uvs[2 * v + 1];  // v up, as both hosts have it
    }
    s += ",\"uvs\":";
    array(s, uvs);
  }
  s += ",\"materials\":[";
  for (size_t m = 0; m < look.materials.size(); ++m) {
    const LookMaterial& lm = look.materials[m];
    if (m) s += ',';
    s += "{\"name\":";
    string_literal(s, lm.name.empty() ? "material " + std::to_string(m) : lm.name);
    s += ",\"color\":";
    array(s, std::vector<float>(lm.base_color, lm.base_color + 4));
    s += ",\"image\":" + std::to_string(lm.base_color_image) + "}";
  }
  s += "],\"face_materials\":[";
  for (size_t t = 0; t < T; ++t) {
    const uint32_t mat = look.triangle_materials[matched->triangles[t]];
    if (t) s += ',';
    s += mat == kNoMaterial ? "-1" : std::to_string(mat);
  }
  s += "],\"images\":[";
  for (size_t n = 0; n < look.images.size(); ++n) {
    if (n) s += ',';
    s += "{\"name\":";
    string_literal(s, look.images[n].name);
    s += ",\"mime\":";
    string_literal(s, look.images[n].mime_type);
    s += ",\"data\":\"" + base64(look.images[n].bytes) + "\"}";
  }
  s += "]}";
  return s;
}

std::string rig_json(const Rig& rig, const std::string& look) {
  const size_t J = rig.bone_count(), F = rig.frame_count(), V = rig.vertex_count();
  std::string s = "{\"name\":";
  string_literal(s, rig.source_name.empty() ? std::string("ossify") : rig.source_name);
  s += ",\"fps\":";
  num(s, rig.fps);
  s += ",\"frames\":" + std::to_string(F) + ",\"positions\":";
  array(s, rig.rest_positions);
  s += ",\"triangles\":";
  array(s, rig.triangles);
  s += ",\"joints\":{\"names\":[";
  for (size_t j = 0; j < J; ++j) {
    if (j) s += ',';
    string_literal(s, rig.bone_names.size() == J && !rig.bone_names[j].empty() ? rig.bone_names[j] : "bone_" + std::to_string(j));
  }
  s += "],\"parents\":";
  array(s, rig.parents);
  s += ",\"rest\":";
  array(s, rig.joints);
  s += "},\"skin\":[";
  for (size_t i = 0; i < V; ++i) {
    if (i) s += ',';
    s += '[';
    bool first = true;
    for (int k = 0; k < 4; ++k) {
      const float w = rig.skin_weights[4 * i + size_t(k)];
      if (w <= 0) continue;
      if (!first) s += ',';
      first = false;
      s += '[' + std::to_string(rig.skin_bones[4 * i + size_t(k)]) + ',';
      num(s, w);
      s += ']';
    }
    s += ']';
  }
  std::vector<float> l_rot(4 * F * J), l_trans(3 * F * J);
  for (size_t k = 0; k < F; ++k) {
    global_to_local<float>(rig.parents, rig.joints, std::span(&rig.rotations[4 * k * J], 4 * J),
                           std::span(&rig.translations[3 * k * J], 3 * J), std::span(&l_rot[4 * k * J], 4 * J),
                           std::span(&l_trans[3 * k * J], 3 * J));
    for (size_t j = 0; j < J && k > 0; ++j) {  // one hemisphere per joint, for smooth curves in the host
      float* q = &l_rot[4 * (k * J + j)];
      const float* p = &l_rot[4 * ((k - 1) * J + j)];
      if (q[0] * p[0] + q[1] * p[1] + q[2] * p[2] + q[3] * p[3] < 0)
        for (int c = 0; c < 4; ++c) q[c] = -q[c];
    }
  }
  // The clips: name, first frame and frame count in the tracks, fps.
  s += "],\"clips\":[";
  const std::vector<Clip> clips = rig.clip_list();
  for (size_t c = 0; c < clips.size(); ++c) {
    if (c) s += ',';
    s += "{\"name\":";
    string_literal(s, clips[c].name.empty() ? "clip " + std::to_string(c) : clips[c].name);
    s += ",\"first\":" + std::to_string(clips[c].first_frame) + ",\"frames\":" + std::to_string(clips[c].frame_count) + ",\"fps\":";
    num(s, clips[c].fps);
    s += '}';
  }
  s += "],\"tracks\":{\"rotation\":";
  array(s, l_rot);
  s += ",\"translation\":";
  array(s, l_trans);
  s += "}";
  if (!look.empty()) s += ",\"look\":" + look;
  s += "}";
  return s;
}

std::string maya_script(const Rig& rig, const std::string& look) {
  return std::string(R"PY(# Rebuilds an Ossify rig in Maya: run in the Script Editor (Python) or with mayapy.
# Uses only maya.cmds and maya.api.OpenMaya. Generated by `ossify export --maya`.
import json

import maya.api.OpenMaya as om
import maya.cmds as cmds

)PY") + data_block(rig, look) + R"PY(

FPS_UNITS = {24.0: "film", 25.0: "pal", 30.0: "ntsc", 48.0: "show", 50.0: "palf", 60.0: "ntscf"}


def build(data=DATA):
    name = data["name"]
    fps = float(data["fps"])
    cmds.currentUnit(time=FPS_UNITS.get(fps, "%gfps" % fps))
    positions, triangles = data["positions"], data["triangles"]
    vertex_count, triangle_count = len(positions) // 3, len(triangles) // 3

    # The mesh, in the rig's vertex order.
    points = om.MFloatPointArray()
    for i in range(vertex_count):
        points.append(om.MFloatPoint(positions[3 * i], positions[3 * i + 1], positions[3 * i + 2]))
    mesh_fn = om.MFnMesh()
    transform = mesh_fn.create(points, [3] * triangle_count, triangles)
    mesh_name = om.MFnDependencyNode(transform).setName(name)
    cmds.sets(mesh_name, edit=True, forceElement="initialShadingGroup")
    # The source's UVs, one per face corner, on the default UV set.
    look = data.get("look", {})
    if "uvs" in look:
        uvs = look["uvs"]
        mesh_fn.setUVs(uvs[0::2], uvs[1::2])
        mesh_fn.assignUVs([3] * triangle_count, list(range(3 * triangle_count)))

    # Joints at their rest positions, parents first (the rig is in topological order).
    names, parents, rest = data["joints"]["names"], data["joints"]["parents"], data["joints"]["rest"]
    joints = []
    for j, joint_name in enumerate(names):
        cmds.select(clear=True)
        joint = cmds.createNode("joint", name=joint_name)
        p = parents[j]
        if p >= 0:
            joint = cmds.parent(joint, joints[p])[0]
        offset = [rest[3 * j + c] - (rest[3 * p + c] if p >= 0 else 0.0) for c in range(3)]
        cmds.setAttr(joint + ".translate", *offset)
        joints.append(joint)

    # The skin: at most 4 influences, exactly the rig's weights.
    skin = cmds.skinCluster(joints, mesh_name, toSelectedBones=True, bindMethod=0, maximumInfluences=4,
                            obeyMaxInfluences=True, normalizeWeights=1, name=name + "_skin")[0]
    # Weights are set verbatim (normalisation off while editing, so Maya does not rescale them).
    cmds.setAttr(skin + ".normalizeWeights", 0)
    for i, influences in enumerate(data["skin"]):
        cmds.skinPercent(skin, "%s.vtx[%d]" % (mesh_name, i), transformValue=[(joints[j], w) for j, w in influences],
                         normalize=False, zeroRemainingInfluences=True)
    cmds.setAttr(skin + ".normalizeWeights", 1)
    influence_count = len(joints)

    # Keys: every joint at every frame, local translation and rotation (rotate order xyz). Each
    # clip on its own time range, one frame apart from the previous clip's, so that no key
    # interpolates into another clip; the ranges and names are kept on the root joint
    # (attribute ossifyClips: JSON [[name, start, end], ...]).
    rotation, translation = data["tracks"]["rotation"], data["tracks"]["translation"]
    ranges = []
    start = 1
    for clip in data["clips"]:
        for k in range(clip["frames"]):
            o0 = (clip["first"] + k) * influence_count
            for j, joint in enumerate(joints):
                o = o0 + j
                t = translation[3 * o:3 * o + 3]
                x, y, z, w = rotation[4 * o:4 * o + 4]
                e = om.MQuaternion(x, y, z, w).asEulerRotation()
                for axis, value in zip("XYZ", t):
                    cmds.setKeyframe(joint, attribute="translate" + axis, time=start + k, value=value)
                for axis, value in zip("XYZ", (e.x, e.y, e.z)):
                    cmds.setKeyframe(joint, attribute="rotate" + axis, time=start + k, value=om.MAngle(value).asDegrees())
        ranges.append([clip["name"], start, start + clip["frames"] - 1])
        start += clip["frames"] + 1
    cmds.filterCurve([j + ".rotate" + a for j in joints for a in "XYZ"], filter="euler")
    cmds.keyTangent(joints, inTangentType="linear", outTangentType="linear")
    root = joints[[i for i, p in enumerate(data["joints"]["parents"]) if p < 0][0]]
    cmds.addAttr(root, longName="ossifyClips", dataType="string")
    cmds.setAttr(root + ".ossifyClips", json.dumps(ranges), type="string")
    cmds.playbackOptions(minTime=ranges[0][1], maxTime=ranges[0][2], animationStartTime=1, animationEndTime=ranges[-1][2])
    return mesh_name, joints, skin


if __name__ == "__main__":
    build()
)PY";
}

std::string blender_script(const Rig& rig, const std::string& look) {
  return std::string(R"PY(# Rebuilds an Ossify rig in Blender: `blender --python THIS.py`, or run it in the Text Editor.
# Uses only bpy and mathutils. Generated by `ossify export --blender`. Coordinates are the rig's
# own (no axis conversion), so the mesh matches the rig vertex for vertex.
import json

import bpy
from mathutils import Quaternion, Vector

)PY") + data_block(rig, look) + R"PY(


def apply_look(mesh, look):
    """The source's UVs (one per face corner) and materials, each with its base colour texture."""
    import base64
    import os
    import tempfile
    if "uvs" in look:
        uvs = look["uvs"]
        layer = mesh.uv_layers.new(name="UVMap")
        for poly in mesh.polygons:
            for k, loop in enumerate(poly.loop_indices):
                o = 6 * poly.index + 2 * k
                layer.data[loop].uv = (uvs[o], uvs[o + 1])
    images = []
    for n, entry in enumerate(look["images"]):
        suffix = ".jpg" if entry["mime"] == "image/jpeg" else ".png"
        fd, path = tempfile.mkstemp(suffix=suffix)
        with os.fdopen(fd, "wb") as f:
            f.write(base64.b64decode(entry["data"]))
        image = bpy.data.images.load(path)
        image.name = entry["name"] or "image %d" % n
        image.pack()
        os.remove(path)
        images.append(image)
    for entry in look["materials"]:
        material = bpy.data.materials.new(entry["name"])
        material.use_nodes = True
        bsdf = material.node_tree.nodes.get("Principled BSDF")
        if bsdf is not None:
            bsdf.inputs["Base Color"].default_value = entry["color"]
            if entry["image"] >= 0:
                texture = material.node_tree.nodes.new("ShaderNodeTexImage")
                texture.image = images[entry["image"]]
                material.node_tree.links.new(texture.outputs["Color"], bsdf.inputs["Base Color"])
        mesh.materials.append(material)
    if look["materials"]:
        face_materials = look["face_materials"]
        for poly in mesh.polygons:
            poly.material_index = max(0, face_materials[poly.index])


def build(data=DATA):
    scene = bpy.context.scene
    name = data["name"]
    positions, triangles = data["positions"], data["triangles"]
    vertex_count = len(positions) // 3
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(positions[3 * i:3 * i + 3]) for i in range(vertex_count)], [],
                     [tuple(triangles[3 * t:3 * t + 3]) for t in range(len(triangles) // 3)])
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    scene.collection.objects.link(obj)
    if "look" in data:
        apply_look(mesh, data["look"])

    # The armature: bone j's head at its rest joint, pointing +Y with no roll, so that its rest
    # matrix is a pure translation and the pose keys are the rig's local transforms.
    names, parents, rest = data["joints"]["names"], data["joints"]["parents"], data["joints"]["rest"]
    lo = [min(positions[c::3]) for c in range(3)]
    hi = [max(positions[c::3]) for c in range(3)]
    length = max(1e-6, 0.02 * sum((h - l) ** 2 for h, l in zip(hi, lo)) ** 0.5)
    armature = bpy.data.armatures.new(name + "_skeleton")
    rig = bpy.data.objects.new(name + "_rig", armature)
    scene.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    bones = []
    for j, bone_name in enumerate(names):
        eb = armature.edit_bones.new(bone_name)
        head = Vector(rest[3 * j:3 * j + 3])
        eb.head, eb.tail, eb.roll = head, head + Vector((0.0, length, 0.0)), 0.0
        if parents[j] >= 0:
            eb.parent = bones[parents[j]]
            eb.use_connect = False
        bones.append(eb)
    bone_names = [b.name for b in bones]
    bpy.ops.object.mode_set(mode="OBJECT")

    # Vertex groups with exactly the rig's weights, and the Armature modifier.
    groups = [obj.vertex_groups.new(name=n) for n in bone_names]
    for i, influences in enumerate(data["skin"]):
        for j, w in influences:
            groups[j].add([i], w, "REPLACE")
    modifier = obj.modifiers.new("Armature", "ARMATURE")
    modifier.object = rig
    modifier.use_vertex_groups = True

    # Keys: pose = rest offset⁻¹ · local transform, for every joint at every frame; one action per
    # clip, named after it (each kept with a fake user), the first clip's active.
    rotation, translation = data["tracks"]["rotation"], data["tracks"]["translation"]
    count = len(names)
    clips = data["clips"]
    fps = float(clips[0]["fps"])
    scene.render.fps = max(1, round(fps))
    scene.render.fps_base = scene.render.fps / fps
    scene.frame_start, scene.frame_end = 1, clips[0]["frames"]
    rig.animation_data_create()
    actions = []
    for clip in clips:
        action = bpy.data.actions.new(clip["name"])
        action.use_fake_user = True
        rig.animation_data.action = action
        for j, bone_name in enumerate(bone_names):
            pb = rig.pose.bones[bone_name]
            pb.rotation_mode = "QUATERNION"
            p = parents[j]
            offset = Vector([rest[3 * j + c] - (rest[3 * p + c] if p >= 0 else 0.0) for c in range(3)])
            for k in range(clip["frames"]):
                o = (clip["first"] + k) * count + j
                x, y, z, w = rotation[4 * o:4 * o + 4]
                q = Quaternion((w, x, y, z))
                # Blender: pose = parent_pose · (parent_rest⁻¹ · rest) · basis, and here
                # parent_rest⁻¹ · rest = translate(offset); so basis = translate(t − offset) · R(q).
                pb.location = Vector(translation[3 * o:3 * o + 3]) - offset
                pb.rotation_quaternion = q
                pb.keyframe_insert("location", frame=k + 1)
                pb.keyframe_insert("rotation_quaternion", frame=k + 1)
        for fc in action.fcurves:
            for kp in fc.keyframe_points:
                kp.interpolation = "LINEAR"
        actions.append(action)
    rig.animation_data.action = actions[0]
    scene.frame_set(1)
    return obj, rig


if __name__ == "__main__":
    build()
)PY";
}

namespace {
Result<std::string> checked_look(const std::string& path, const Rig& rig, const SourceLook* look) {
  if (Status st = validate_rig(rig); !st) return Error{path + ": " + st.message()};
  if (!look) return std::string();
  auto json = look_json(rig, *look);
  if (!json) return Error{path + ": " + json.message()};
  return json;
}
}  // namespace

Status write_maya_script(const std::string& path, const Rig& rig, const SourceLook* look) {
  auto json = checked_look(path, rig, look);
  if (!json) return Error{json.message()};
  return write_file_atomic(path, std::string_view(maya_script(rig, *json)));
}

Status write_blender_script(const std::string& path, const Rig& rig, const SourceLook* look) {
  auto json = checked_look(path, rig, look);
  if (!json) return Error{json.message()};
  return write_file_atomic(path, std::string_view(blender_script(rig, *json)));
}

}  // namespace ossify
