// FBX and Collada (.fbx, .dae) as mesh-animation input, read by assimp (Debian libassimp-dev) and
// baked at a fixed rate into per-frame vertex positions, by the glTF bake's rules (gltf_bake.h).
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "ossify/formats/gltf_bake.h"
#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/result.h"
#include "ossify/formats/source_look.h"

namespace ossify {

// Whether `path` names a file this reader takes (.fbx or .dae, any case).
bool is_assimp_input(const std::string& path);

// Bakes every triangle of every mesh of every node, depth first from the root, into one mesh, in
// the file's vertex order (assimp only triangulates; nothing is welded here, as with glTF):
//  - node animation channels (position, rotation, scaling keys; linear, rotations by slerp,
//    clamped to the first and last key) at t0 + k/fps over the span of the clip's keys [t0, t1],
//    in seconds (ticks / ticks
//    per second; 25 when the file states none, as assimp does);
//  - skins: each vertex Σ w · global(bone) · offset · p, weights normalised; a vertex of a skinned
//    mesh with no weight, and every vertex of an unskinned mesh, under its node's global transform;
//  - morph targets (assimp's anim meshes) by morph-mesh channels, weights interpolated linearly.
// The rest pose is every mesh under its node's rest global transform, morph weights zero. When
// the file has a skin, `reference` holds its skeleton and weights. Errors name `path`: unreadable
// or malformed files (assimp's reason), no animation, no triangles, an unknown --clip.
Result<MeshAnimation> bake_assimp(const std::string& path, const GltfBakeOptions& options = {});

// The same, from bytes in memory; `extension` ("fbx", "dae") picks the format, `name` is used in
// errors. For the fuzz target.
Result<MeshAnimation> bake_assimp_memory(std::span<const uint8_t> bytes, const std::string& extension,
                                         const std::string& name, const GltfBakeOptions& options = {});

// The look of an FBX or Collada source (source_look.h) under look.link, whose parts must be the
// ones bake_assimp gives: rest positions, normals, the first texture coordinates, each mesh's
// material (base or diffuse colour, opacity, and its base colour or diffuse texture: embedded, or
// a PNG or JPEG file beside the source; one that is neither is left out).
Status read_assimp_look(const std::string& path, SourceLook& look);

// The names of the file's animations, in index order.
Result<std::vector<std::string>> list_assimp_clips(const std::string& path);

}  // namespace ossify
