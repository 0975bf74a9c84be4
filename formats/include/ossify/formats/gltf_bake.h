// glTF 2.0 (.gltf or .glb) as mesh-animation input: the animated scene is evaluated ("baked") at a
// fixed rate into per-frame vertex positions.
#pragma once

#include <string>
#include <vector>

#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/result.h"

namespace ossify {

struct GltfBakeOptions {
  float fps = 30.0f;  // sampling rate; frames are at t0 + k/fps over the clip's [t0, t1]
  // Which animation: its name, or its index as decimal text. Empty means the first one.
  std::string clip;
};

// Bakes every triangle primitive of every mesh node in the default scene into one mesh. Node TRS
// channels (LINEAR, STEP, CUBICSPLINE), skins (inverse bind matrices, JOINTS_0/WEIGHTS_0 as ubyte,
// ushort or float) and morph-target weights are evaluated. The rest pose is the bind pose: skinned
// vertices as stored, other vertices under their node's rest transform, no morph weights.
// When the mesh is skinned, `reference` holds the true skeleton and weights.
Result<MeshAnimation> bake_gltf(const std::string& path, const GltfBakeOptions& options = {});

// The names of the file's animations, in index order (unnamed ones as "").
Result<std::vector<std::string>> list_gltf_clips(const std::string& path);

}  // namespace ossify
