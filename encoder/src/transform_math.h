// Rotation helpers shared by the encoder's sources (private).
#pragma once

#include "ossify/encoder/rigid_record.h"

namespace ossify::encoder::detail {

// Row-major 3x3 rotation of a unit quaternion (w, x, y, z).
inline void rotation_matrix(const RigidTransform& t, double R[9]) {
  const double w = t.quat[0], x = t.quat[1], y = t.quat[2], z = t.quat[3];
  R[0] = w * w + x * x - y * y - z * z, R[1] = 2 * (x * y - w * z), R[2] = 2 * (x * z + w * y);
  R[3] = 2 * (x * y + w * z), R[4] = w * w - x * x + y * y - z * z, R[5] = 2 * (y * z - w * x);
  R[6] = 2 * (x * z - w * y), R[7] = 2 * (y * z + w * x), R[8] = w * w - x * x - y * y + z * z;
}

// out = R p + t, for a float or double point.
template <class P>
inline void apply(const double R[9], const RigidTransform& t, const P* p, double out[3]) {
  for (int c = 0; c < 3; ++c)
    out[c] = R[3 * c] * double(p[0]) + R[3 * c + 1] * double(p[1]) + R[3 * c + 2] * double(p[2]) + t.translation[size_t(c)];
}

}  // namespace ossify::encoder::detail
