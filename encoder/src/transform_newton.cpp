#include "transform_newton.h"

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <unordered_map>
#include <utility>
#include <vector>

#include "transform_math.h"

namespace ossify::encoder::detail {

namespace {

// Σ_i ‖Σ_s w_is (R_js v_i + t_js) − v_ik‖²; each vertex's skinned position into `x` (V x 3), and
// its position under each carried slot's bone alone into `under` (V x 4 x 3).
double frame_error(const MeshAnimation& a, const SkinWeights& skin, size_t J, size_t k, const RigidTransform* tr,
                   std::vector<double>& x, std::vector<double>& under) {
  const size_t V = a.vertex_count();
  std::vector<double> R(9 * J);
  for (size_t j = 0; j < J; ++j) rotation_matrix(tr[j], &R[9 * j]);
  const auto f = a.frame(k);
  double e = 0;
  for (size_t i = 0; i < V; ++i) {
    double p[3] = {0, 0, 0};
    for (size_t s = 0; s < 4; ++s) {
      const double w = skin.weights[4 * i + s];
      if (!(w > 0)) continue;
      const size_t j = skin.bones[4 * i + s];
      double* q = &under[12 * i + 3 * s];
      apply(&R[9 * j], tr[j], &a.rest[3 * i], q);
      for (int c = 0; c < 3; ++c) p[c] += w * q[c];
    }
    for (int c = 0; c < 3; ++c) {
      x[3 * i + size_t(c)] = p[c];
      const double d = p[c] - double(f[3 * i + size_t(c)]);
      e += d * d;
    }
  }
  return e;
}

// exp(ω) ⊗ q: q followed by a turn of |ω| about ω (scene axes), renormalised.
std::array<double, 4> rotate_by(const std::array<double, 3>& omega, const std::array<double, 4>& q) {
  const double angle = std::sqrt(omega[0] * omega[0] + omega[1] * omega[1] + omega[2] * omega[2]);
  double w = 1, x = 0, y = 0, z = 0;
  if (angle > 0) {
    const double s = std::sin(0.5 * angle) / angle;
    w = std::cos(0.5 * angle), x = s * omega[0], y = s * omega[1], z = s * omega[2];
  }
  std::array<double, 4> r{w * q[0] - x * q[1] - y * q[2] - z * q[3], w * q[1] + x * q[0] + y * q[3] - z * q[2],
                          w * q[2] - x * q[3] + y * q[0] + z * q[1], w * q[3] + x * q[2] - y * q[1] + z * q[0]};
  const double n = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]);
  for (double& c : r) c /= n;
  return r;
}

}  // namespace

NewtonFrameFit newton_frame_fit(const MeshAnimation& a, const SkinWeights& skin, size_t J, size_t k, RigidTransform* tr,
                                int max_steps, double min_relative_gain) {
  const size_t V = a.vertex_count(), n = 6 * J;
  const auto f = a.frame(k);
  std::vector<double> x(3 * V), trial_x(3 * V), under(12 * V), trial_under(12 * V);
  double error = frame_error(a, skin, J, k, tr, x, under);
  int step = 0;
  if (J == 0 || V == 0 || !(error > 0)) return {error, step};
  // The pattern: a 6x6 block for every pair of bones that share a vertex (and every bone), summed
  // densely per pair, then written into the sparse matrix.
  // Blocks 0..J-1 are the diagonal ones; each vertex's pairs of carried slots name their block.
  std::unordered_map<uint64_t, int32_t> index;
  std::vector<std::pair<size_t, size_t>> pairs;
  auto block_of = [&](size_t p, size_t q) {
    const auto [it, fresh] = index.try_emplace(uint64_t(p) * J + q, int32_t(pairs.size()));
    if (fresh) pairs.emplace_back(p, q);
    return it->second;
  };
  for (size_t j = 0; j < J; ++j) block_of(j, j);
  std::vector<int32_t> slot_blocks(16 * V, -1);
  for (size_t i = 0; i < V; ++i)
    for (size_t s = 0; s < 4; ++s)
      for (size_t t = 0; t < 4; ++t)
        if (skin.weights[4 * i + s] > 0 && skin.weights[4 * i + t] > 0)
          slot_blocks[16 * i + 4 * s + t] = block_of(skin.bones[4 * i + s], skin.bones[4 * i + t]);
  std::vector<Eigen::Matrix<double, 6, 6>> sums(pairs.size());
  std::vector<Eigen::Triplet<double>> entries;
  entries.reserve(36 * pairs.size());
  Eigen::SparseMatrix<double> H(static_cast<Eigen::Index>(n), static_cast<Eigen::Index>(n));
  auto assemble = [&](double damping, const Eigen::VectorXd* diagonal, double ridge) {
    entries.clear();
    for (size_t b = 0; b < pairs.size(); ++b)
      for (int r = 0; r < 6; ++r)
        for (int c = 0; c < 6; ++c) {
          const Eigen::Index row = Eigen::Index(6 * pairs[b].first) + r, col = Eigen::Index(6 * pairs[b].second) + c;
          double v = sums[b](r, c);
          if (row == col && diagonal) v += damping * (*diagonal)(row) + ridge;
          entries.emplace_back(int(row), int(col), v);
        }
    H.setFromTriplets(entries.begin(), entries.end());
  };
  // Up to kDenseUnknowns the dense factorisation is the faster one.
  constexpr size_t kDenseUnknowns = 240;
  const bool dense = n <= kDenseUnknowns;
  Eigen::MatrixXd Hd;
  Eigen::LDLT<Eigen::MatrixXd> dense_ldlt;
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt;
  if (!dense) {
    assemble(0, nullptr, 0);
    ldlt.analyzePattern(H);
  }
  std::vector<RigidTransform> trial(J);
  std::vector<double> centre(3 * J), mass(J);
  double lambda = 1e-4;
  while (step < max_steps) {
    // Each bone's weighted centre in the frame, about which its rotation step turns.
    std::fill(centre.begin(), centre.end(), 0.0);
    std::fill(mass.begin(), mass.end(), 0.0);
    for (size_t i = 0; i < V; ++i)
      for (size_t s = 0; s < 4; ++s) {
        const double w = skin.weights[4 * i + s];
        if (!(w > 0)) continue;
        const size_t j = skin.bones[4 * i + s];
        mass[j] += w;
        for (int c = 0; c < 3; ++c) centre[3 * j + size_t(c)] += w * x[3 * i + size_t(c)];
      }
    for (size_t j = 0; j < J; ++j)
      for (int c = 0; c < 3; ++c) centre[3 * j + size_t(c)] /= std::max(mass[j], 1e-300);
    // The normal equations: vertex i's residual moves by Σ_s w_s (ω_j × (x_is − c_j) + τ_j),
    // x_is its position under bone j_s alone.
    for (auto& b : sums) b.setZero();
    Eigen::VectorXd g = Eigen::VectorXd::Zero(Eigen::Index(n));
    for (size_t i = 0; i < V; ++i) {
      Eigen::Matrix<double, 3, 6> A[4];
      size_t bones[4], slots[4], m = 0;
      for (size_t s = 0; s < 4; ++s) {
        const double w = skin.weights[4 * i + s];
        if (!(w > 0)) continue;
        const size_t j = skin.bones[4 * i + s];
        const double* q = &under[12 * i + 3 * s];
        const double d[3] = {q[0] - centre[3 * j], q[1] - centre[3 * j + 1], q[2] - centre[3 * j + 2]};
        // ω × d = −[d]× ω
        A[m] << 0, d[2], -d[1], 1, 0, 0,  //
            -d[2], 0, d[0], 0, 1, 0,      //
            d[1], -d[0], 0, 0, 0, 1;
        A[m] *= w;
        slots[m] = s;
        bones[m++] = j;
      }
      const Eigen::Vector3d r(x[3 * i] - double(f[3 * i]), x[3 * i + 1] - double(f[3 * i + 1]), x[3 * i + 2] - double(f[3 * i + 2]));
      for (size_t p = 0; p < m; ++p) {
        g.segment<6>(Eigen::Index(6 * bones[p])) += A[p].transpose() * r;
        for (size_t q = 0; q < m; ++q) sums[size_t(slot_blocks[16 * i + 4 * slots[p] + slots[q]])].noalias() += A[p].transpose() * A[q];
      }
    }
    Eigen::VectorXd diagonal(static_cast<Eigen::Index>(n));
    for (size_t j = 0; j < J; ++j) diagonal.segment<6>(Eigen::Index(6 * j)) = sums[j].diagonal();
    const double scale = diagonal.maxCoeff();
    bool accepted = false;
    for (int attempt = 0; attempt < 12 && !accepted; ++attempt) {
      Eigen::VectorXd delta;
      if (dense) {
        Hd.setZero(Eigen::Index(n), Eigen::Index(n));
        for (size_t b = 0; b < pairs.size(); ++b)
          Hd.block<6, 6>(Eigen::Index(6 * pairs[b].first), Eigen::Index(6 * pairs[b].second)) = sums[b];
        Hd.diagonal() += lambda * diagonal + Eigen::VectorXd::Constant(Eigen::Index(n), 1e-12 * scale);
        dense_ldlt.compute(Hd);
        if (dense_ldlt.info() != Eigen::Success) {
          lambda *= 10;
          continue;
        }
        delta = dense_ldlt.solve(-g);
      } else {
        assemble(lambda, &diagonal, 1e-12 * scale);
        ldlt.factorize(H);
        if (ldlt.info() != Eigen::Success) {
          lambda *= 10;
          continue;
        }
        delta = ldlt.solve(-g);
      }
      for (size_t j = 0; j < J; ++j) {
        const std::array<double, 3> omega{delta(Eigen::Index(6 * j)), delta(Eigen::Index(6 * j + 1)), delta(Eigen::Index(6 * j + 2))};
        trial[j].quat = rotate_by(omega, tr[j].quat);
        // x' = exp(ω)(x − c) + c + τ: the translation of R' v + t' with R' = exp(ω) R.
        RigidTransform turn;
        turn.quat = rotate_by(omega, {1, 0, 0, 0});
        double Q[9];
        rotation_matrix(turn, Q);
        for (int c = 0; c < 3; ++c) {
          double moved = 0;
          for (int e = 0; e < 3; ++e) moved += Q[3 * c + e] * (tr[j].translation[size_t(e)] - centre[3 * j + size_t(e)]);
          trial[j].translation[size_t(c)] = moved + centre[3 * j + size_t(c)] + delta(Eigen::Index(6 * j + 3 + size_t(c)));
        }
      }
      const double next = frame_error(a, skin, J, k, trial.data(), trial_x, trial_under);
      if (next < error) {
        const double gain = (error - next) / error;
        std::copy(trial.begin(), trial.end(), tr);
        x.swap(trial_x);
        under.swap(trial_under);
        error = next;
        lambda = std::max(lambda / 3, 1e-9);
        accepted = true;
        ++step;
        if (gain < min_relative_gain) return {error, step};
      } else {
        lambda *= 4;
      }
    }
    if (!accepted) break;
  }
  return {error, step};
}

}  // namespace ossify::encoder::detail
