#include "ossify/runtime/player.h"

#include <algorithm>
#include <cmath>

#include "ossify/formats/rig_pose.h"

namespace ossify::runtime {

Player::Player(const Rig& rig, size_t clip) : rig_(rig) {
  const size_t J = rig.bone_count();
  const std::vector<Clip> clips = rig.clip_list();
  const size_t first = clip < clips.size() ? clips[clip].first_frame : 0;
  frames_ = clip < clips.size() ? clips[clip].frame_count : 0;
  fps_ = clip < clips.size() ? clips[clip].fps : rig.fps;
  const size_t F = frames_;
  local_rot_.resize(4 * F * J);
  local_trans_.resize(3 * F * J);
  for (size_t k = 0; k < F; ++k)
    global_to_local<float>(rig.parents, rig.joints, std::span(&rig.rotations[4 * (first + k) * J], 4 * J),
                           std::span(&rig.translations[3 * (first + k) * J], 3 * J), std::span(&local_rot_[4 * k * J], 4 * J),
                           std::span(&local_trans_[3 * k * J], 3 * J));
  l_rot_.resize(4 * J), l_trans_.resize(3 * J), g_rot_.resize(4 * J), g_trans_.resize(3 * J);
}

double Player::duration() const {
  return frames_ > 1 && fps_ > 0 ? double(frames_ - 1) / fps_ : 0.0;
}

Matrix3x4 palette_matrix(const float q[4], const float t[3]) {
  const float x = q[0], y = q[1], z = q[2], w = q[3];
  return Matrix3x4{{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y), t[0],  //
                    2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x), t[1],  //
                    2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y), t[2]}};
}

bool Player::sample(double seconds, PlaybackMode mode, std::span<Matrix3x4> palette) const {
  const size_t J = rig_.bone_count(), F = frames_;
  if (palette.size() != J || F == 0) return false;
  double f = std::isfinite(seconds) ? seconds * fps_ : 0.0;
  if (mode == PlaybackMode::kLoop && F > 1) {
    f = std::fmod(f, double(F - 1));
    if (f < 0) f += double(F - 1);
  }
  f = std::clamp(f, 0.0, double(F - 1));
  const size_t k0 = std::min(size_t(f), F - 1), k1 = std::min(k0 + 1, F - 1);
  const float u = float(f - double(k0));
  const float* ra = &local_rot_[4 * k0 * J];
  const float* rb = &local_rot_[4 * k1 * J];
  const float* ta = &local_trans_[3 * k0 * J];
  const float* tb = &local_trans_[3 * k1 * J];
  for (size_t j = 0; j < J; ++j) {
    const float* a = ra + 4 * j;
    const float* b = rb + 4 * j;
    const float sign = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] < 0 ? -1.0f : 1.0f;  // shortest arc
    float q[4], n = 0;
    for (int c = 0; c < 4; ++c) q[c] = a[c] * (1 - u) + sign * b[c] * u, n += q[c] * q[c];
    const float inv = 1.0f / std::sqrt(n);
    for (int c = 0; c < 4; ++c) l_rot_[4 * j + size_t(c)] = q[c] * inv;
    for (int c = 0; c < 3; ++c) l_trans_[3 * j + size_t(c)] = ta[3 * j + size_t(c)] * (1 - u) + tb[3 * j + size_t(c)] * u;
    local_to_global_bone<float>(j, rig_.parents, rig_.joints, l_rot_, l_trans_, g_rot_, g_trans_);
    palette[j] = palette_matrix(&g_rot_[4 * j], &g_trans_[3 * j]);
  }
  return true;
}

}  // namespace ossify::runtime
