// Sampling a rig at any time: interpolates the stored frames and returns the skinning palette.
#pragma once

#include <span>
#include <vector>

#include "ossify/formats/rig.h"
#include "ossify/runtime/skinning_job.h"

namespace ossify::runtime {

enum class PlaybackMode { kClamp, kLoop };

class Player {
 public:
  // Keeps a reference to `rig`, which must outlive the player. Scratch is sized once here.
  explicit Player(const Rig& rig);

  // Writes the palette (J matrices) for time `seconds` (frame = seconds * fps). Rotations are
  // nlerped on the shortest arc, translations lerped. `palette` must hold bone_count() entries;
  // returns false otherwise. Allocates nothing.
  bool sample(double seconds, PlaybackMode mode, std::span<Matrix3x4> palette) const;

  size_t bone_count() const { return rig_.bone_count(); }
  double duration() const;  // (frames - 1) / fps

 private:
  const Rig& rig_;
};

}  // namespace ossify::runtime
