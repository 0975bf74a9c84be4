#include "ossify/runtime/player.h"

#include <algorithm>
#include <cmath>
#include <glm/gtc/quaternion.hpp>

namespace ossify::runtime {

Player::Player(const Rig& rig) : rig_(rig) {}

double Player::duration() const {
  return rig_.frame_count() > 1 && rig_.fps > 0 ? double(rig_.frame_count() - 1) / rig_.fps : 0.0;
}

bool Player::sample(double seconds, PlaybackMode mode, std::span<Matrix3x4> palette) const {
  const size_t J = rig_.bone_count(), F = rig_.frame_count();
  if (palette.size() != J || F == 0) return false;
  double f = std::isfinite(seconds) ? seconds * rig_.fps : 0.0;
  if (mode == PlaybackMode::kLoop && F > 1) {
    f = std::fmod(f, double(F - 1));
    if (f < 0) f += double(F - 1);
  }
  f = std::clamp(f, 0.0, double(F - 1));
  const size_t k0 = std::min(size_t(f), F - 1), k1 = std::min(k0 + 1, F - 1);
  const float u = float(f - double(k0));
  for (size_t j = 0; j < J; ++j) {
    const float* a = &rig_.rotations[4 * (k0 * J + j)];
    const float* b = &rig_.rotations[4 * (k1 * J + j)];
    glm::quat qa(a[3], a[0], a[1], a[2]), qb(b[3], b[0], b[1], b[2]);
    if (glm::dot(qa, qb) < 0) qb = -qb;  // shortest arc
    glm::quat q = glm::normalize(qa * (1 - u) + qb * u);
    glm::mat3 R = glm::mat3_cast(q);
    const float* ta = &rig_.translations[3 * (k0 * J + j)];
    const float* tb = &rig_.translations[3 * (k1 * J + j)];
    float* m = palette[j].m;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) m[4 * r + c] = R[c][r];  // GLM is column-major
      m[4 * r + 3] = ta[r] * (1 - u) + tb[r] * u;
    }
  }
  return true;
}

}  // namespace ossify::runtime
