// Minimal double-precision TRS / 4x4 maths for evaluating glTF scenes (private to ossify_io, which
// must not depend on Eigen or GLM). Matrices are column-major like glTF: m[col*4 + row].
#pragma once

#include <array>
#include <cmath>

namespace ossify::detail {

using Mat4 = std::array<double, 16>;
using Vec3 = std::array<double, 3>;
using Quat = std::array<double, 4>;  // x, y, z, w as in glTF

inline Mat4 identity4() { return {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}; }

inline Mat4 mul(const Mat4& a, const Mat4& b) {
  Mat4 r{};
  for (int c = 0; c < 4; ++c)
    for (int rr = 0; rr < 4; ++rr) {
      double s = 0;
      for (int k = 0; k < 4; ++k) s += a[k * 4 + rr] * b[c * 4 + k];
      r[c * 4 + rr] = s;
    }
  return r;
}

inline Vec3 transform_point(const Mat4& m, const double p[3]) {
  return {m[0] * p[0] + m[4] * p[1] + m[8] * p[2] + m[12], m[1] * p[0] + m[5] * p[1] + m[9] * p[2] + m[13],
          m[2] * p[0] + m[6] * p[1] + m[10] * p[2] + m[14]};
}

// T * R * S, as glTF composes a node's local transform.
inline Mat4 compose_trs(const Vec3& t, const Quat& q, const Vec3& s) {
  double x = q[0], y = q[1], z = q[2], w = q[3];
  double n = std::sqrt(x * x + y * y + z * z + w * w);
  if (n > 0) x /= n, y /= n, z /= n, w /= n;
  Mat4 m{};
  m[0] = (1 - 2 * (y * y + z * z)) * s[0];
  m[1] = (2 * (x * y + z * w)) * s[0];
  m[2] = (2 * (x * z - y * w)) * s[0];
  m[4] = (2 * (x * y - z * w)) * s[1];
  m[5] = (1 - 2 * (x * x + z * z)) * s[1];
  m[6] = (2 * (y * z + x * w)) * s[1];
  m[8] = (2 * (x * z + y * w)) * s[2];
  m[9] = (2 * (y * z - x * w)) * s[2];
  m[10] = (1 - 2 * (x * x + y * y)) * s[2];
  m[12] = t[0], m[13] = t[1], m[14] = t[2], m[15] = 1;
  return m;
}

// Spherical interpolation on the shortest arc.
inline Quat slerp(Quat a, Quat b, double u) {
  double d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
  if (d < 0) {
    for (double& c : b) c = -c;
    d = -d;
  }
  double wa, wb;
  if (d > 0.9995) {
    wa = 1 - u, wb = u;
  } else {
    double th = std::acos(std::min(1.0, d)), s = std::sin(th);
    wa = std::sin((1 - u) * th) / s, wb = std::sin(u * th) / s;
  }
  Quat r;
  double n = 0;
  for (int c = 0; c < 4; ++c) r[c] = wa * a[c] + wb * b[c], n += r[c] * r[c];
  n = std::sqrt(n);
  if (n > 0)
    for (double& c : r) c /= n;
  return r;
}

// Inverse of an affine 4x4 (bottom row 0 0 0 1); returns false when singular.
inline bool invert_affine(const Mat4& m, Mat4& out) {
  double a = m[0], b = m[4], c = m[8], d = m[1], e = m[5], f = m[9], g = m[2], h = m[6], i = m[10];
  double A = e * i - f * h, B = -(d * i - f * g), C = d * h - e * g;
  double det = a * A + b * B + c * C;
  if (std::fabs(det) < 1e-300) return false;
  double inv[9] = {A / det, -(b * i - c * h) / det, (b * f - c * e) / det,
                   B / det, (a * i - c * g) / det,  -(a * f - c * d) / det,
                   C / det, -(a * h - b * g) / det, (a * e - b * d) / det};
  out = identity4();
  // inv is row-major [r][c]
  for (int r = 0; r < 3; ++r)
    for (int cc = 0; cc < 3; ++cc) out[cc * 4 + r] = inv[r * 3 + cc];
  for (int r = 0; r < 3; ++r) out[12 + r] = -(inv[r * 3] * m[12] + inv[r * 3 + 1] * m[13] + inv[r * 3 + 2] * m[14]);
  return true;
}

}  // namespace ossify::detail
