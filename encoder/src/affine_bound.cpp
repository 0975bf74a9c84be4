#include "ossify/encoder/affine_bound.h"

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <algorithm>
#include <cstdint>
#include <string>
#include <unordered_map>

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
  // M = Σ_i u_i u_iᵀ with u_i = Σ_s w_is e_j ⊗ ṽ_i (4J): block-sparse, a 4x4 block for each pair
  // of bones that share a vertex, so a sparse factorization keeps rigs of thousands of bones cheap.
  const Eigen::Index n = Eigen::Index(4 * J);
  std::unordered_map<uint64_t, Eigen::Matrix4d> blocks;  // (bone a, bone b) -> its 4x4 block
  for (size_t i = 0; i < V; ++i) {
    const Eigen::Vector4d v = rest(i);
    const Eigen::Matrix4d vv = v * v.transpose();
    for (size_t s = 0; s < 4; ++s) {
      const double ws = skin.weights[4 * i + s];
      if (ws == 0) continue;
      for (size_t q = 0; q < 4; ++q) {
        const double wq = skin.weights[4 * i + q];
        if (wq == 0) continue;
        const uint64_t key = uint64_t(skin.bones[4 * i + s]) << 32 | skin.bones[4 * i + q];
        auto [at, fresh] = blocks.try_emplace(key, Eigen::Matrix4d::Zero());
        at->second += ws * wq * vv;
      }
    }
  }
  std::vector<Eigen::Triplet<double>> entries;
  entries.reserve(blocks.size() * 16);
  for (const auto& [key, block] : blocks)
    for (Eigen::Index r = 0; r < 4; ++r)
      for (Eigen::Index c = 0; c < 4; ++c)
        entries.emplace_back(Eigen::Index(4 * (key >> 32)) + r, Eigen::Index(4 * (key & 0xffffffffu)) + c, block(r, c));
  Eigen::SparseMatrix<double> M(n, n);
  M.setFromTriplets(entries.begin(), entries.end());
  // A ridge of 1e-12 of the largest diagonal entry: directions no vertex constrains (a bone no vertex
  // carries, or carries in one plane only) stay at zero, and the fit is an actual affine one.
  double top = 0;
  for (Eigen::Index d = 0; d < n; ++d) top = std::max(top, M.coeff(d, d));
  Eigen::SparseMatrix<double> ridge(n, n);
  ridge.setIdentity();
  M += (1e-12 * (top > 0 ? top : 1.0)) * ridge;
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(M);
  if (ldlt.info() != Eigen::Success) return Error{"the skin's normal matrix could not be factored"};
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
    const Eigen::MatrixXd X = ldlt.solve(B);  // 4J x 3: bone j's map is the block's transpose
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
