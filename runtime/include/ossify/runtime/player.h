// Sampling a rig at any time: interpolates each bone's local (parent-relative) transform between the
// stored frames, composes the global transforms down the hierarchy, and returns the skinning palette.
// Index letters: j bone, k frame.
#pragma once

#include <memory>
#include <span>
#include <vector>

#include "ossify/formats/rig.h"
#include "ossify/runtime/skinning_job.h"

namespace ossify::runtime {

enum class PlaybackMode { kClamp, kLoop };

struct ClipTracks;  // animation_jobs.h

class Player {
 public:
  // Keeps a reference to `rig`, which must outlive the player, and derives the local tracks of
  // its clip `clip` (clip_list(); the first by default, an out-of-range index gives none) once.
  // All scratch is sized here. A character's several clips and their blends: animation_jobs.h.
  explicit Player(const Rig& rig, size_t clip = 0);

  // Writes the palette (J matrices, rest -> pose) for time `seconds` (frame = seconds * the clip's fps).
  // Local rotations are nlerped on the shortest arc and local translations lerped, so that joints
  // stay attached between frames; at integer frames the stored global transforms come back (to
  // float rounding). kClamp holds the end frames; kLoop wraps over duration(). `palette` must hold
  // bone_count() entries, else returns false. Allocates nothing. Not thread-safe (one Player per
  // thread): it composes into member scratch.
  bool sample(double seconds, PlaybackMode mode, std::span<Matrix3x4> palette) const;

  size_t bone_count() const { return rig_.bone_count(); }
  double duration() const;  // the clip's (frames - 1) / fps

  Player(Player&&) noexcept;
  ~Player();

 private:
  const Rig& rig_;
  std::unique_ptr<ClipTracks> clip_;  // the clip's local tracks; sampled by a SamplingJob
  mutable std::vector<float> l_rot_, l_trans_, g_rot_, g_trans_;  // J x 4, J x 3: one frame's scratch
};

// The palette entry of a global transform: rotation (x, y, z, w) and translation as [R | t].
Matrix3x4 palette_matrix(const float rotation[4], const float translation[3]);

}  // namespace ossify::runtime
