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

// Row-major 3x4 [R | t] of a transform.
inline void matrix3x4(const RigidTransform& t, double M[12]) {
  double R[9];
  rotation_matrix(t, R);
  for (int c = 0; c < 3; ++c) {
    for (int x = 0; x < 3; ++x) M[4 * c + x] = R[3 * c + x];
    M[4 * c + 3] = t.translation[size_t(c)];
  }
}

// A transform fitted on positions centred at c0 (rest) and ck (frame), moved back to scene
// coordinates: pk = R (p0' + c0) + T' + ck  =>  T = T' + ck − R c0.
inline RigidTransform uncentred(RigidTransform t, const double c0[3], const double ck[3]) {
  double R[9];
  rotation_matrix(t, R);
  for (int d = 0; d < 3; ++d)
    t.translation[size_t(d)] += ck[d] - (R[3 * d] * c0[0] + R[3 * d + 1] * c0[1] + R[3 * d + 2] * c0[2]);
  return t;
}

}  // namespace ossify::encoder::detail
