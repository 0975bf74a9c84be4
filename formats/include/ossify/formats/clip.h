// Clips: named stretches of one animation's frames. A character keeps all its animations over one
// mesh, skin and skeleton, its frames back to back, and a clip table says where each begins.
// Index letter: k frame.
#pragma once

#include <cstddef>
#include <span>
#include <string>
#include <vector>

#include "ossify/formats/result.h"

namespace ossify {

// Frames [first_frame, first_frame + frame_count) of the animation, played at `fps`.
struct Clip {
  std::string name;
  float fps = 30.0f;
  size_t first_frame = 0;
  size_t frame_count = 0;
};

// `clips` when it is not empty, else one clip of all `frames` named `name` at `fps` (what a rig
// or animation without a clip table holds).
std::vector<Clip> clip_table(std::span<const Clip> clips, const std::string& name, float fps, size_t frames);

// Checks that `clips` (empty, or) lies back to back over exactly `frames` frames, in order, each
// with at least one frame and a positive finite fps. The error names the clip.
Status check_clips(std::span<const Clip> clips, size_t frames);

// The clip `which` names: its name, else its index (decimal). -1 when none does.
int find_clip(std::span<const Clip> clips, const std::string& which);

}  // namespace ossify
