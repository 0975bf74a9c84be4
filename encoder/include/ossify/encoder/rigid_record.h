// The rigid error function of Schaefer & Yuksel (SGP 2007, §3): for a set of triangles and one
// frame k, the 17 additive integrals from which the best rigid transform rest -> frame k, and its
// integrated squared error, follow in closed form. Merging two clusters adds their records.
#pragma once

#include <array>
#include <cstddef>

namespace ossify::encoder {

// All integrals are over the rest-pose surface (the rest-pose area is the measure in every frame),
// with p0 the rest position and pk the frame-k position of the same surface point.
// A trivial aggregate on purpose: `RigidRecord{}` is all zeros, while the clustering's pools of
// records (F per cluster) are allocated without a zeroing pass.
struct RigidRecord {
  double area;   // A = ∫ 1
  double p0[3];  // ∫ p0
  double pk[3];  // ∫ pk
  double m[9];   // ∫ p0 pkᵀ, row-major: m[3a+b] = ∫ p0_a pk_b
  double q;      // ∫ (|p0|² + |pk|²)

  // this += sign * o; sign -1 takes a part back out of a sum.
  RigidRecord& add_scaled(const RigidRecord& o, double sign) {
    area += sign * o.area;
    for (int c = 0; c < 3; ++c) p0[c] += sign * o.p0[c], pk[c] += sign * o.pk[c];
    for (int c = 0; c < 9; ++c) m[c] += sign * o.m[c];
    q += sign * o.q;
    return *this;
  }

  RigidRecord& operator+=(const RigidRecord& o) {
    area += o.area;
    for (int c = 0; c < 3; ++c) p0[c] += o.p0[c], pk[c] += o.pk[c];
    for (int c = 0; c < 9; ++c) m[c] += o.m[c];
    q += o.q;
    return *this;
  }
};
static_assert(sizeof(RigidRecord) == 17 * sizeof(double), "the record is exactly 17 numbers");

// The exact record of one triangle with rest corners a[0..2] and frame corners b[0..2] (xyz each),
// integrated over the rest triangle's area. A degenerate triangle gives an all-zero record.
RigidRecord triangle_record(const double a[3][3], const double b[3][3]);

// A rigid transform p -> R p + t, with R given as a unit quaternion (w, x, y, z).
struct RigidTransform {
  std::array<double, 4> quat{1, 0, 0, 0};  // w, x, y, z
  std::array<double, 3> translation{0, 0, 0};
};

// `x` as a rig track stores it (rig.h): the rotation as (x, y, z, w) and the translation, in float.
inline void to_track(const RigidTransform& x, float rotation[4], float translation[3]) {
  rotation[0] = float(x.quat[1]), rotation[1] = float(x.quat[2]), rotation[2] = float(x.quat[3]), rotation[3] = float(x.quat[0]);
  for (int c = 0; c < 3; ++c) translation[c] = float(x.translation[size_t(c)]);
}

// min over rotations R and translations T of ∫ |R p0 + T - pk|², clamped at 0. Uses the quartic
// characteristic polynomial of Horn's matrix with Newton's method (no eigen-decomposition): this is
// the clustering's inner loop. Returns 0 for an empty record.
double rigid_error(const RigidRecord& r);

// out[k] = rigid_error(a[k] + b[k]) for k < count: the clustering's merge cost, frame by frame.
// Bit for bit the scalar function's values (the same operations in the same order, per lane); on
// a CPU with AVX2 four frames run at once, so the Newton iterations of different frames overlap
// instead of waiting on each other's divisions.
void merged_rigid_errors(const RigidRecord* a, const RigidRecord* b, size_t count, double* out);

// out[k] = rigid_error(r[k]) for k < count, bit for bit, four at a time the same way.
void rigid_errors(const RigidRecord* r, size_t count, double* out);

// The minimiser of rigid_error: the top eigenvector of Horn's 4x4 matrix, and T = p̄k - R p̄0.
// Always a proper rotation, also for planar clusters and single triangles; identity when the record
// constrains nothing (zero area, or a point).
RigidTransform rigid_transform(const RigidRecord& r);

// Largest eigenvalue of Horn's matrix N(M) for the centred 3x3 cross-covariance M (row-major), by
// Newton on the characteristic quartic from an upper bound. Exposed for tests and benchmarks.
double horn_lambda_max(const double m[9], double upper_bound);

// The same, by Eigen's SelfAdjointEigenSolver: the reference the fast path is measured against.
double horn_lambda_max_eigen(const double m[9]);

}  // namespace ossify::encoder
