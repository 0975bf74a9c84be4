#include "ossify/encoder/rigid_record.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "cpu_features.h"
#include "transform_math.h"

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define OSSIFY_RIGID_X86 1
#endif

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

namespace {

// b null: out[k] = rigid_error(a[k]).
void merged_rigid_errors_scalar(const RigidRecord* a, const RigidRecord* b, size_t count, double* out) {
  for (size_t k = 0; k < count; ++k) {
    RigidRecord m = a[k];
    if (b) m += b[k];
    out[k] = rigid_error(m);
  }
}

#ifdef OSSIFY_RIGID_X86
// Field `f` (in doubles from the record's start) of a[0..3] + b[0..3], or of a[0..3] alone.
template <bool kSum>
__attribute__((target("avx2"), always_inline)) inline __m256d summed_field(const RigidRecord* a, const RigidRecord* b,
                                                                          size_t f) {
  constexpr size_t S = sizeof(RigidRecord) / sizeof(double);
  const double* x = reinterpret_cast<const double*>(a) + f;
  const __m256d va = _mm256_set_pd(x[3 * S], x[2 * S], x[S], x[0]);
  if constexpr (!kSum) return va;
  const double* y = reinterpret_cast<const double*>(b) + f;
  return _mm256_add_pd(va, _mm256_set_pd(y[3 * S], y[2 * S], y[S], y[0]));
}

__attribute__((target("avx2"), always_inline)) inline __m256d mul(__m256d x, __m256d y) { return _mm256_mul_pd(x, y); }
// x0 x1 − y0 y1, as the scalar 2x2 minors are written.
__attribute__((target("avx2"), always_inline)) inline __m256d sub2(__m256d x0, __m256d x1, __m256d y0, __m256d y1) {
  return _mm256_sub_pd(_mm256_mul_pd(x0, x1), _mm256_mul_pd(y0, y1));
}

// rigid_error, centred() and horn_lambda_max above, four records per register: every expression
// keeps the scalar code's operands and association, a lane leaves the Newton loop exactly where
// the scalar loop would break, and FMA contraction is off for this file (encoder/CMakeLists.txt),
// so each lane's bits are the scalar function's.
template <bool kSum>
__attribute__((target("avx2"))) void merged_rigid_errors_avx2(const RigidRecord* a, const RigidRecord* b, size_t count,
                                                              double* out) {
  const __m256d zero = _mm256_setzero_pd(), one = _mm256_set1_pd(1.0);
  const __m256d sign = _mm256_set1_pd(-0.0);
  size_t k = 0;
  for (; k + 4 <= count; k += 4) {
    const RigidRecord* ra = a + k;
    const RigidRecord* rb = kSum ? b + k : nullptr;
    const __m256d area = summed_field<kSum>(ra, rb, 0);
    __m256d p0[3], pk[3], mr[9];
    for (int c = 0; c < 3; ++c) p0[c] = summed_field<kSum>(ra, rb, 1 + size_t(c)), pk[c] = summed_field<kSum>(ra, rb, 4 + size_t(c));
    for (int c = 0; c < 9; ++c) mr[c] = summed_field<kSum>(ra, rb, 7 + size_t(c));
    const __m256d q = summed_field<kSum>(ra, rb, 16);
    const __m256d has_area = _mm256_cmp_pd(area, zero, _CMP_GT_OQ);
    // centred()
    const __m256d inv = _mm256_div_pd(one, area);
    __m256d s[9];
    for (int x = 0; x < 3; ++x)
      for (int y = 0; y < 3; ++y)
        s[3 * x + y] = _mm256_sub_pd(mr[3 * x + y], _mm256_mul_pd(_mm256_mul_pd(p0[x], pk[y]), inv));
    __m256d sq = _mm256_mul_pd(p0[0], p0[0]);
    sq = _mm256_add_pd(sq, _mm256_mul_pd(p0[1], p0[1]));
    sq = _mm256_add_pd(sq, _mm256_mul_pd(p0[2], p0[2]));
    sq = _mm256_add_pd(sq, _mm256_mul_pd(pk[0], pk[0]));
    sq = _mm256_add_pd(sq, _mm256_mul_pd(pk[1], pk[1]));
    sq = _mm256_add_pd(sq, _mm256_mul_pd(pk[2], pk[2]));
    const __m256d qhat = _mm256_sub_pd(q, _mm256_mul_pd(sq, inv));
    const __m256d has_q = _mm256_cmp_pd(qhat, zero, _CMP_GT_OQ);
    // horn_lambda_max(s, 0.5 * qhat)
    __m256d f2 = _mm256_mul_pd(s[0], s[0]);
    for (int c = 1; c < 9; ++c) f2 = _mm256_add_pd(f2, _mm256_mul_pd(s[c], s[c]));
    const __m256d has_f2 = _mm256_cmp_pd(f2, zero, _CMP_GT_OQ);
    const __m256d Sxx = s[0], Sxy = s[1], Sxz = s[2], Syx = s[3], Syy = s[4], Syz = s[5], Szx = s[6], Szy = s[7], Szz = s[8];
    const __m256d nSxx = _mm256_xor_pd(Sxx, sign);
    const __m256d n[16] = {_mm256_add_pd(_mm256_add_pd(Sxx, Syy), Szz), _mm256_sub_pd(Syz, Szy), _mm256_sub_pd(Szx, Sxz),
                           _mm256_sub_pd(Sxy, Syx), _mm256_sub_pd(Syz, Szy), _mm256_sub_pd(_mm256_sub_pd(Sxx, Syy), Szz),
                           _mm256_add_pd(Sxy, Syx), _mm256_add_pd(Szx, Sxz), _mm256_sub_pd(Szx, Sxz), _mm256_add_pd(Sxy, Syx),
                           _mm256_sub_pd(_mm256_add_pd(nSxx, Syy), Szz), _mm256_add_pd(Syz, Szy), _mm256_sub_pd(Sxy, Syx),
                           _mm256_add_pd(Szx, Sxz), _mm256_add_pd(Syz, Szy), _mm256_add_pd(_mm256_sub_pd(nSxx, Syy), Szz)};
    // det3(s)
    const __m256d det3 = _mm256_add_pd(_mm256_sub_pd(mul(s[0], sub2(s[4], s[8], s[5], s[7])), mul(s[1], sub2(s[3], s[8], s[5], s[6]))),
                                       mul(s[2], sub2(s[3], s[7], s[4], s[6])));
    // det4(n)
    const __m256d s0 = sub2(n[0], n[5], n[4], n[1]), s1 = sub2(n[0], n[6], n[4], n[2]), s2 = sub2(n[0], n[7], n[4], n[3]);
    const __m256d s3 = sub2(n[1], n[6], n[5], n[2]), s4 = sub2(n[1], n[7], n[5], n[3]), s5 = sub2(n[2], n[7], n[6], n[3]);
    const __m256d c5 = sub2(n[10], n[15], n[14], n[11]), c4 = sub2(n[9], n[15], n[13], n[11]), c3 = sub2(n[9], n[14], n[13], n[10]);
    const __m256d c2_ = sub2(n[8], n[15], n[12], n[11]), c1_ = sub2(n[8], n[14], n[12], n[10]), c0_ = sub2(n[8], n[13], n[12], n[9]);
    __m256d det4 = _mm256_sub_pd(mul(s0, c5), mul(s1, c4));
    det4 = _mm256_add_pd(det4, mul(s2, c3));
    det4 = _mm256_add_pd(det4, mul(s3, c2_));
    det4 = _mm256_sub_pd(det4, mul(s4, c1_));
    det4 = _mm256_add_pd(det4, mul(s5, c0_));
    const __m256d c2 = mul(_mm256_set1_pd(-2.0), f2), c1 = mul(_mm256_set1_pd(-8.0), det3), c0 = det4;
    const __m256d ub = mul(_mm256_set1_pd(0.5), qhat);
    const __m256d root = _mm256_sqrt_pd(mul(_mm256_set1_pd(3.0), f2));
    __m256d lambda = _mm256_blendv_pd(ub, root, _mm256_cmp_pd(root, ub, _CMP_LT_OQ));  // std::min(ub, root)
    lambda = _mm256_blendv_pd(root, lambda, _mm256_cmp_pd(lambda, zero, _CMP_GT_OQ));
    __m256d active = _mm256_and_pd(_mm256_and_pd(has_area, has_q), has_f2);
    const __m256d four = _mm256_set1_pd(4.0), two = _mm256_set1_pd(2.0), tol = _mm256_set1_pd(1e-8);
    const __m256d two_c2 = mul(two, c2);
    for (int it = 0; it < 60 && _mm256_movemask_pd(active) != 0; ++it) {
      const __m256d l2 = mul(lambda, lambda);
      const __m256d f = _mm256_add_pd(_mm256_add_pd(mul(_mm256_add_pd(l2, c2), l2), mul(c1, lambda)), c0);
      const __m256d df = _mm256_add_pd(_mm256_add_pd(mul(mul(four, l2), lambda), mul(two_c2, lambda)), c1);
      active = _mm256_and_pd(active, _mm256_cmp_pd(df, zero, _CMP_GT_OQ));
      const __m256d step = _mm256_div_pd(f, df);
      lambda = _mm256_blendv_pd(lambda, _mm256_sub_pd(lambda, step), active);
      const __m256d done = _mm256_cmp_pd(_mm256_andnot_pd(sign, step), mul(tol, _mm256_andnot_pd(sign, lambda)), _CMP_LE_OQ);
      active = _mm256_andnot_pd(done, active);
    }
    lambda = _mm256_and_pd(lambda, has_f2);  // horn_lambda_max returns 0 when f2 is not > 0
    const __m256d e = _mm256_max_pd(_mm256_sub_pd(qhat, mul(two, lambda)), zero);  // std::max(0.0, ·)
    _mm256_storeu_pd(out + k, _mm256_and_pd(e, _mm256_and_pd(has_area, has_q)));
  }
  merged_rigid_errors_scalar(a + k, kSum ? b + k : nullptr, count - k, out + k);
}

#endif

}  // namespace

void merged_rigid_errors(const RigidRecord* a, const RigidRecord* b, size_t count, double* out) {
#ifdef OSSIFY_RIGID_X86
  if (detail::cpu_has_avx2()) return merged_rigid_errors_avx2<true>(a, b, count, out);
#endif
  merged_rigid_errors_scalar(a, b, count, out);
}

void rigid_errors(const RigidRecord* r, size_t count, double* out) {
#ifdef OSSIFY_RIGID_X86
  if (detail::cpu_has_avx2()) return merged_rigid_errors_avx2<false>(r, nullptr, count, out);
#endif
  merged_rigid_errors_scalar(r, nullptr, count, out);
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
