// One entry point for every mesh-animation input the CLI accepts.
#pragma once

#include <string>

#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/progress.h"
#include "ossify/formats/result.h"

namespace ossify {

struct LoadOptions {
  std::string rest_obj;  // --rest: required for .pc2 and .mdd, optional override elsewhere
  float fps = 30.0f;     // --fps: glTF bake rate, and the rate of point caches
  std::string clip;      // --clip: glTF animation name or index
  bool weld = false;     // weld coincident vertices (positions equal at rest and in every frame)
};

// Dispatches on the input: a folder of .obj frames, a .pc2, a .mdd, a .gltf or a .glb.
Result<MeshAnimation> load_mesh_animation(const std::string& input, const LoadOptions& options = {},
                                          const ProgressFn& progress = {});

}  // namespace ossify
