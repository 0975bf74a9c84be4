#include "ossify/encoder/affine_bound.h"

#include <Eigen/Dense>
#include <algorithm>
#include <string>

namespace ossify::encoder {

Result<std::vector<double>> affine_bound_squared_errors(const MeshAnimation& a, const SkinWeights& skin, size_t J) {
  const size_t V = a.vertex_count(), F = a.frame_count();
  if (skin.bones.size() != 4 * V || skin.weights.size() != 4 * V) return Error{"the skin does not match the animation's vertices"};
  for (uint16_t j : skin.bones)
    if (j >= J) return Error{"the skin names bone " + std::to_string(j) + " of " + std::to_string(J)};
  // ṽ in centred, scaled coordinates: the same affine family, a better-conditioned matrix.
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < V; ++i) centre += Eigen::Vector3d(a.rest[3 * i], a.rest[3 * i + 1], a.rest[3 * i + 2]);
  if (V > 0) centre /= double(V);
  double scale = 0;
  for (size_t i = 0; i < V; ++i)
    scale = std::max(scale, (Eigen::Vector3d(a.rest[3 * i], a.rest[3 * i + 1], a.rest[3 * i + 2]) - centre).norm());
  if (!(scale > 0)) scale = 1;
  auto rest = [&](size_t i) {
    const Eigen::Vector3d p = (Eigen::Vector3d(a.rest[3 * i], a.rest[3 * i + 1], a.rest[3 * i + 2]) - centre) / scale;
    return Eigen::Vector4d(p.x(), p.y(), p.z(), 1.0);
  };
  // M = Σ_i u_i u_iᵀ with u_i = Σ_s w_is e_j ⊗ ṽ_i (4J).
  const Eigen::Index n = Eigen::Index(4 * J);
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(n, n);
  for (size_t i = 0; i < V; ++i) {
    const Eigen::Vector4d v = rest(i);
    const Eigen::Matrix4d vv = v * v.transpose();
    for (size_t s = 0; s < 4; ++s) {
      const double ws = skin.weights[4 * i + s];
      if (ws == 0) continue;
      for (size_t q = 0; q < 4; ++q) {
        const double wq = skin.weights[4 * i + q];
        if (wq == 0) continue;
        M.block<4, 4>(Eigen::Index(4 * skin.bones[4 * i + s]), Eigen::Index(4 * skin.bones[4 * i + q])) += ws * wq * vv;
      }
    }
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(M);
  const Eigen::VectorXd& lambda = eig.eigenvalues();
  const double top = n > 0 ? lambda(n - 1) : 0.0;
  Eigen::VectorXd inv = Eigen::VectorXd::Zero(n);
  for (Eigen::Index e = 0; e < n; ++e)
    if (lambda(e) > 1e-12 * top) inv(e) = 1.0 / lambda(e);
  const Eigen::MatrixXd pinv = eig.eigenvectors() * inv.asDiagonal() * eig.eigenvectors().transpose();
  std::vector<double> out(F, 0.0);
  Eigen::MatrixXd B(n, 3);
  for (size_t k = 0; k < F; ++k) {
    const auto f = a.frame(k);
    B.setZero();
    for (size_t i = 0; i < V; ++i) {
      const Eigen::Vector4d v = rest(i);
      const Eigen::RowVector3d p(f[3 * i], f[3 * i + 1], f[3 * i + 2]);
      for (size_t s = 0; s < 4; ++s)
        if (skin.weights[4 * i + s] != 0)
          B.block<4, 3>(Eigen::Index(4 * skin.bones[4 * i + s]), 0) += skin.weights[4 * i + s] * v * p;
    }
    const Eigen::MatrixXd X = pinv * B;  // 4J x 3: bone j's map is the block's transpose
    double e = 0;
    for (size_t i = 0; i < V; ++i) {
      const Eigen::Vector4d v = rest(i);
      Eigen::RowVector3d p = Eigen::RowVector3d::Zero();
      for (size_t s = 0; s < 4; ++s)
        if (skin.weights[4 * i + s] != 0)
          p += skin.weights[4 * i + s] * (v.transpose() * X.block<4, 3>(Eigen::Index(4 * skin.bones[4 * i + s]), 0));
      e += (p - Eigen::RowVector3d(f[3 * i], f[3 * i + 1], f[3 * i + 2])).squaredNorm();
    }
    out[k] = e;
  }
  return out;
}

}  // namespace ossify::encoder
