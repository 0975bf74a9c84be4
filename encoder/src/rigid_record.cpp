#include "ossify/encoder/rigid_record.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "transform_math.h"

namespace ossify::encoder {

RigidRecord triangle_record(const double a[3][3], const double b[3][3]) {
  RigidRecord r{};
  double e1[3], e2[3];
  for (int c = 0; c < 3; ++c) e1[c] = a[1][c] - a[0][c], e2[c] = a[2][c] - a[0][c];
  double cx = e1[1] * e2[2] - e1[2] * e2[1], cy = e1[2] * e2[0] - e1[0] * e2[2], cz = e1[0] * e2[1] - e1[1] * e2[0];
  const double A = 0.5 * std::sqrt(cx * cx + cy * cy + cz * cz);
  if (!(A > 0)) return r;
  double sa[3], sb[3];
  for (int c = 0; c < 3; ++c) sa[c] = a[0][c] + a[1][c] + a[2][c], sb[c] = b[0][c] + b[1][c] + b[2][c];
  r.area = A;
  for (int c = 0; c < 3; ++c) r.p0[c] = A * sa[c] / 3.0, r.pk[c] = A * sb[c] / 3.0;
  // Exact second moments of a linear map over a triangle: (A/12)(Σ a_m b_mᵀ + s_a s_bᵀ).
  const double s = A / 12.0;
  for (int x = 0; x < 3; ++x)
    for (int y = 0; y < 3; ++y)
      r.m[3 * x + y] = s * (a[0][x] * b[0][y] + a[1][x] * b[1][y] + a[2][x] * b[2][y] + sa[x] * sb[y]);
  double qa = 0, qb = 0;
  for (int m = 0; m < 3; ++m)
    for (int c = 0; c < 3; ++c) qa += a[m][c] * a[m][c], qb += b[m][c] * b[m][c];
  for (int c = 0; c < 3; ++c) qa += sa[c] * sa[c], qb += sb[c] * sb[c];
  r.q = s * (qa + qb);
  return r;
}

namespace {

// The centred cross-covariance M = Mraw - P0 Pkᵀ / A and the centred Q̂.
void centred(const RigidRecord& r, double m[9], double& qhat) {
  const double inv = 1.0 / r.area;
  for (int x = 0; x < 3; ++x)
    for (int y = 0; y < 3; ++y) m[3 * x + y] = r.m[3 * x + y] - r.p0[x] * r.pk[y] * inv;
  qhat = r.q - (r.p0[0] * r.p0[0] + r.p0[1] * r.p0[1] + r.p0[2] * r.p0[2] + r.pk[0] * r.pk[0] + r.pk[1] * r.pk[1] +
                r.pk[2] * r.pk[2]) * inv;
}

// Horn's symmetric, traceless 4x4 matrix, row-major.
void horn_matrix(const double s[9], double n[16]) {
  const double Sxx = s[0], Sxy = s[1], Sxz = s[2], Syx = s[3], Syy = s[4], Syz = s[5], Szx = s[6], Szy = s[7], Szz = s[8];
  const double v[16] = {Sxx + Syy + Szz, Syz - Szy,        Szx - Sxz,        Sxy - Syx,
                        Syz - Szy,       Sxx - Syy - Szz,  Sxy + Syx,        Szx + Sxz,
                        Szx - Sxz,       Sxy + Syx,        -Sxx + Syy - Szz, Syz + Szy,
                        Sxy - Syx,       Szx + Sxz,        Syz + Szy,        -Sxx - Syy + Szz};
  std::copy(v, v + 16, n);
}

double det3(const double m[9]) {
  return m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6]) + m[2] * (m[3] * m[7] - m[4] * m[6]);
}

double det4(const double n[16]) {
  // Laplace expansion by 2x2 minors of the first two rows.
  const double s0 = n[0] * n[5] - n[4] * n[1], s1 = n[0] * n[6] - n[4] * n[2], s2 = n[0] * n[7] - n[4] * n[3];
  const double s3 = n[1] * n[6] - n[5] * n[2], s4 = n[1] * n[7] - n[5] * n[3], s5 = n[2] * n[7] - n[6] * n[3];
  const double c5 = n[10] * n[15] - n[14] * n[11], c4 = n[9] * n[15] - n[13] * n[11], c3 = n[9] * n[14] - n[13] * n[10];
  const double c2 = n[8] * n[15] - n[12] * n[11], c1 = n[8] * n[14] - n[12] * n[10], c0 = n[8] * n[13] - n[12] * n[9];
  return s0 * c5 - s1 * c4 + s2 * c3 + s3 * c2 - s4 * c1 + s5 * c0;
}

}  // namespace

double horn_lambda_max(const double s[9], double upper_bound) {
  double f2 = 0;
  for (int c = 0; c < 9; ++c) f2 += s[c] * s[c];
  if (!(f2 > 0)) return 0.0;
  // det(N - λI) = λ⁴ + c2 λ² + c1 λ + c0 (Horn 1987): all roots real, so Newton started above the
  // largest root descends monotonically onto it.
  double n[16];
  horn_matrix(s, n);
  const double c2 = -2.0 * f2, c1 = -8.0 * det3(s), c0 = det4(n);
  double lambda = std::min(upper_bound, std::sqrt(3.0 * f2));
  if (!(lambda > 0)) lambda = std::sqrt(3.0 * f2);
  for (int it = 0; it < 60; ++it) {
    const double l2 = lambda * lambda;
    const double f = (l2 + c2) * l2 + c1 * lambda + c0;
    const double df = 4.0 * l2 * lambda + 2.0 * c2 * lambda + c1;
    if (!(df > 0)) break;  // at (or numerically past) a multiple root: the current value is it
    const double step = f / df;
    lambda -= step;
    // Convergence is quadratic at a simple root: after a step of 1e-8 relative, the next one
    // would be below the rounding of λ.
    if (std::fabs(step) <= 1e-8 * std::fabs(lambda)) break;
  }
  return lambda;
}

double horn_lambda_max_eigen(const double s[9]) {
  double n[16];
  horn_matrix(s, n);
  Eigen::Matrix4d N = Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(n);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> es(N, Eigen::EigenvaluesOnly);
  return es.eigenvalues()(3);
}

double rigid_error(const RigidRecord& r) {
  if (!(r.area > 0)) return 0.0;
  double m[9], qhat;
  centred(r, m, qhat);
  if (!(qhat > 0)) return 0.0;
  // λ_max <= Q̂/2 because the error is non-negative: a tight start for Newton.
  const double lambda = horn_lambda_max(m, 0.5 * qhat);
  return std::max(0.0, qhat - 2.0 * lambda);
}

RigidTransform rigid_transform(const RigidRecord& r) {
  RigidTransform t;
  if (!(r.area > 0)) return t;
  double m[9], qhat;
  centred(r, m, qhat);
  double n[16];
  horn_matrix(m, n);
  Eigen::Matrix4d N = Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(n);
  Eigen::Vector4d q(1, 0, 0, 0);
  if (N.cwiseAbs().maxCoeff() > 0) {
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> es(N);
    q = es.eigenvectors().col(3).normalized();
    if (q(0) < 0) q = -q;  // one canonical hemisphere
  }
  t.quat = {q(0), q(1), q(2), q(3)};
  double R[9];
  detail::rotation_matrix(t, R);
  const double inv = 1.0 / r.area;
  for (int c = 0; c < 3; ++c)
    t.translation[size_t(c)] = r.pk[c] * inv - (R[3 * c] * r.p0[0] + R[3 * c + 1] * r.p0[1] + R[3 * c + 2] * r.p0[2]) * inv;
  return t;
}

}  // namespace ossify::encoder
