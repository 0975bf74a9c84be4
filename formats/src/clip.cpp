#include "ossify/formats/clip.h"

#include <charconv>
#include <cmath>

namespace ossify {

std::vector<Clip> clip_table(std::span<const Clip> clips, const std::string& name, float fps, size_t frames) {
  if (!clips.empty()) return {clips.begin(), clips.end()};
  return {Clip{name, fps, 0, frames}};
}

Status check_clips(std::span<const Clip> clips, size_t frames) {
  if (clips.empty()) return {};
  size_t next = 0;
  for (size_t c = 0; c < clips.size(); ++c) {
    const Clip& clip = clips[c];
    const std::string which = "clip " + std::to_string(c) + " (" + clip.name + ")";
    if (clip.first_frame != next) return Error{which + " does not start where the previous clip ends"};
    if (clip.frame_count == 0) return Error{which + " has no frames"};
    if (!(std::isfinite(clip.fps) && clip.fps > 0)) return Error{which + " has no positive fps"};
    if (clip.frame_count > frames - next) return Error{which + " runs past the last frame"};
    next += clip.frame_count;
  }
  if (next != frames) return Error{"the clips cover " + std::to_string(next) + " of " + std::to_string(frames) + " frames"};
  return {};
}

int find_clip(std::span<const Clip> clips, const std::string& which) {
  for (size_t c = 0; c < clips.size(); ++c)
    if (clips[c].name == which) return int(c);
  size_t index = 0;
  const char* end = which.data() + which.size();
  auto [p, ec] = std::from_chars(which.data(), end, index);
  if (ec == std::errc() && p == end && !which.empty() && index < clips.size()) return int(index);
  return -1;
}

}  // namespace ossify
