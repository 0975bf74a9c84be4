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

namespace ossify {

// The JSON object both scripts embed: name, fps, frames, positions (V x 3), triangles (T x 3),
// joints {names, parents, rest (J x 3)}, skin (per vertex [[joint, weight], ...], weights summing
// to 1), tracks {rotation (F x J x 4, x y z w, local, one hemisphere per joint), translation
// (F x J x 3, local)}. Local transforms follow rig_pose.h.
std::string rig_json(const Rig& rig);

std::string maya_script(const Rig& rig);
std::string blender_script(const Rig& rig);

// Atomic writes of the scripts; errors name `path`. Fails when the rig does not validate.
Status write_maya_script(const std::string& path, const Rig& rig);
Status write_blender_script(const std::string& path, const Rig& rig);

}  // namespace ossify
