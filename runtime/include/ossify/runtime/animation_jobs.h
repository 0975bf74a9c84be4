// A character's clips at run time, in ozz-animation's split: immutable clip data built once from
// a Rig (ClipLibrary), then jobs that a game runs every frame, each a plain struct of caller-owned
// spans with Validate() and Run() that allocates nothing:
//   SamplingJob      one clip at a time -> a local pose;
//   BlendingJob      several local poses with weights -> one local pose (crossfades, locomotion);
//   LocalToModelJob  a local pose -> the model (global) pose and, optionally, the skinning palette.
// A local pose is J rotations (x, y, z, w; unit) and J translations of each bone relative to its
// parent about the joints (rig_pose.h). Index letters: j bone, k frame.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "ossify/formats/rig.h"
#include "ossify/runtime/player.h"
#include "ossify/runtime/skinning_job.h"

namespace ossify::runtime {

// One clip's local tracks: F x J x 4 rotations and F x J x 3 translations, frame-major.
struct ClipTracks {
  std::string name;
  float fps = 30.0f;
  size_t frame_count = 0;
  std::vector<float> rotations, translations;
  double duration() const { return frame_count > 1 ? double(frame_count - 1) / fps : 0.0; }
};

// Every clip of a rig (Rig::clip_list()), its global tracks turned local once. Allocates.
class ClipLibrary {
 public:
  explicit ClipLibrary(const Rig& rig);
  size_t clip_count() const { return clips_.size(); }
  size_t bone_count() const { return bones_; }
  const ClipTracks& clip(size_t c) const { return clips_[c]; }
  // The clip named `which`, else the one at that index (decimal); nullptr when none is.
  const ClipTracks* find(std::string_view which) const;
  // One clip's local tracks (what the constructor makes of each). Allocates.
  static ClipTracks clip_tracks(const Rig& rig, const Clip& clip);

 private:
  std::vector<ClipTracks> clips_;
  size_t bones_ = 0;
};

// The local pose of `clip` at `seconds` (frame = seconds · fps): each bone's rotation nlerped on
// the shortest arc and its translation lerped between the two nearest frames; kClamp holds the
// ends, kLoop wraps over the clip's duration. Never reads another clip's frames.
struct SamplingJob {
  const ClipTracks* clip = nullptr;
  double seconds = 0;
  PlaybackMode mode = PlaybackMode::kClamp;
  std::span<float> rotations;     // J x 4, written
  std::span<float> translations;  // J x 3, written

  // A clip with frames, whose bone count the spans match.
  bool Validate() const;
  bool Run() const;  // returns Validate()
};

// One input of a blend: a local pose and its weight (≥ 0).
struct BlendLayer {
  std::span<const float> rotations;     // J x 4
  std::span<const float> translations;  // J x 3
  float weight = 0;
};

// The weighted blend of local poses, bone by bone: rotations as the normalised weighted sum with
// each layer's quaternion on the first layer's side (nlerp on the shortest arc), translations as
// the weighted mean. The weights need not sum to 1; only their ratios count.
struct BlendingJob {
  std::span<const BlendLayer> layers;
  std::span<float> rotations;     // J x 4, written
  std::span<float> translations;  // J x 3, written

  // At least one layer, every layer the output's size, weights finite and ≥ 0 with a positive sum.
  bool Validate() const;
  bool Run() const;  // returns Validate()
};

// A local pose composed down the hierarchy into model (global, rest -> pose) transforms, and
// optionally the palette the skinning jobs take.
struct LocalToModelJob {
  std::span<const int32_t> parents;           // J, parents[j] < j
  std::span<const float> joints;              // J x 3, rest joint positions
  std::span<const float> rotations;           // J x 4, local
  std::span<const float> translations;        // J x 3, local
  std::span<float> model_rotations;           // J x 4, written
  std::span<float> model_translations;        // J x 3, written
  std::span<Matrix3x4> palette;               // empty, or J: written

  bool Validate() const;
  bool Run() const;  // returns Validate()
};

}  // namespace ossify::runtime
