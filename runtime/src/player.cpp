#include "ossify/runtime/player.h"

#include "ossify/formats/rig_pose.h"
#include "ossify/runtime/animation_jobs.h"

namespace ossify::runtime {

Player::Player(const Rig& rig, size_t clip) : rig_(rig), clip_(std::make_unique<ClipTracks>()) {
  const size_t J = rig.bone_count();
  const std::vector<Clip> clips = rig.clip_list();
  if (clip < clips.size()) *clip_ = ClipLibrary::clip_tracks(rig, clips[clip]);
  l_rot_.resize(4 * J), l_trans_.resize(3 * J), g_rot_.resize(4 * J), g_trans_.resize(3 * J);
}

Player::Player(Player&&) noexcept = default;
Player::~Player() = default;

double Player::duration() const { return clip_->duration(); }

Matrix3x4 palette_matrix(const float q[4], const float t[3]) {
  const float x = q[0], y = q[1], z = q[2], w = q[3];
  return Matrix3x4{{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y), t[0],  //
                    2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x), t[1],  //
                    2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y), t[2]}};
}

bool Player::sample(double seconds, PlaybackMode mode, std::span<Matrix3x4> palette) const {
  if (palette.size() != rig_.bone_count()) return false;
  return SamplingJob{clip_.get(), seconds, mode, l_rot_, l_trans_}.Run() &&
         LocalToModelJob{rig_.parents, rig_.joints, l_rot_, l_trans_, g_rot_, g_trans_, palette}.Run();
}

}  // namespace ossify::runtime
