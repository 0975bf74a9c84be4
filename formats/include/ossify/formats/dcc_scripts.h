// Python scripts that rebuild a rig inside Maya (maya.cmds and maya.api.OpenMaya only) and Blender
// (bpy), with no plug-in: the mesh in the rig's vertex order, the joints at their rest positions
// in the hierarchy, the skin with exactly the rig's weights (at most 4 per vertex), and every joint
// keyed at every frame. The rig travels as one JSON literal, `DATA`, between the lines
// "# --- ossify data begin ---" and "# --- ossify data end ---", so that tools (and our tests) can
// read it back without running the host application.
#pragma once

#include <string>

#include "ossify/formats/result.h"
#include "ossify/formats/rig.h"
#include "ossify/formats/source_look.h"

namespace ossify {

// The JSON object both scripts embed: name, fps, frames, positions (V x 3), triangles (T x 3),
// joints {names, parents, rest (J x 3)}, skin (per vertex [[joint, weight], ...], weights summing
// to 1), tracks {rotation (F x J x 4, x y z w, local, one hemisphere per joint), translation
// (F x J x 3, local)}. Local transforms follow rig_pose.h.
// `look`, when not empty, is look_json's object, kept as member "look".
std::string rig_json(const Rig& rig, const std::string& look = {});

// The source's look for the scripts: {source, uvs (T x 3 x 2, one per rig triangle corner, v up
// as Maya and Blender have it; absent without texture coordinates), materials [{name, color
// (RGBA), image (index or −1)}], face_materials (T, index or −1), images [{name, mime, data
// (base64)}]}. Fails when a rig triangle has no counterpart in the source.
Result<std::string> look_json(const Rig& rig, const SourceLook& look);

// With a look, Maya applies its UVs; Blender its UVs and materials, with the base colour images
// packed into the .blend.
std::string maya_script(const Rig& rig, const std::string& look = {});
std::string blender_script(const Rig& rig, const std::string& look = {});

// Atomic writes of the scripts, with `look` when given; errors name `path`. Fails when the rig
// does not validate or the look does not match it.
Status write_maya_script(const std::string& path, const Rig& rig, const SourceLook* look = nullptr);
Status write_blender_script(const std::string& path, const Rig& rig, const SourceLook* look = nullptr);

}  // namespace ossify
