// One entry point for every mesh-animation input the CLI accepts.
#pragma once

#include <string>
#include <vector>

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

// A character's clips: every input, one clip each, and for a glTF input every animation that
// `clips` names (each --clip: a name or an index; "all": every animation in the file; none:
// options.clip, else the first), joined by join_clips over the first clip's rest mesh (or
// options.rest_obj). A clip is named after its glTF animation, else after its input. Welding
// (options.weld) runs once, on the joined frames, so every clip shares one welded mesh. One input
// and one clip give exactly what load_mesh_animation does. Errors name the input.
Result<MeshAnimation> load_clips(const std::vector<std::string>& inputs, const LoadOptions& options,
                                 const std::vector<std::string>& clips = {}, const ProgressFn& progress = {});

}  // namespace ossify
