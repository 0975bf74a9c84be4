// glTF 2.0 export of a rig: a skinned mesh, the skeleton as a node hierarchy, and one animation.
//
// Joint j is a node whose rest transform is the translation q_j − q_parent (q_j for a root), so
// its rest global matrix is translate(q_j) and its inverse bind matrix translate(−q_j). Each frame
// keys the joint's local rotation and translation (rig_pose.h's global_to_local), which makes
// node_global · IBM equal the rig's bone transform exactly: a glTF client skins what the runtime
// skins. Weights are unorm16 that sum to exactly 65535.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "ossify/formats/result.h"
#include "ossify/formats/rig.h"
#include "ossify/formats/source_look.h"

namespace ossify {

// Serialises `rig` as glTF: binary (.glb) when `binary`, else JSON with the buffer embedded as a
// data URI. Fails when the rig does not validate.
//
// Without `look`, the mesh is the rig's own: positions, smooth normals, the skin. With `look`
// (read_source_look: the rig's source, checked against it), the mesh is the source's, in its
// vertex order and primitive split, with the rig's skin (each source vertex the skin of the rig
// vertex it became) in place of any skin or morph targets it had:
//  - a glTF source keeps every attribute (texture coordinates, normals, tangents, colours), its
//    materials, textures and samplers, and its images, embedded;
//  - an OBJ source gives its v/vt/vn corners, one primitive per material, and each material's
//    Kd and map_Kd as base colour factor and texture; an FBX or Collada source the same from
//    its meshes and materials (read_assimp_look).
Result<std::vector<uint8_t>> export_gltf(const Rig& rig, bool binary, const SourceLook* look = nullptr);

// export_gltf, written atomically to `path`; .glb gives binary, .gltf JSON. Errors name `path`.
Status write_gltf(const std::string& path, const Rig& rig, const SourceLook* look = nullptr);

}  // namespace ossify
