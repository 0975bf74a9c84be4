#include "ossify/encoder/refinement.h"

#include <algorithm>
#include <cmath>

#include "parallel.h"
#include "transform_math.h"

namespace ossify::encoder {

double skinning_squared_error(const MeshAnimation& a, const SkinWeights& skin, const std::vector<RigidTransform>& tr,
                              size_t J, int threads) {
  const size_t V = a.vertex_count(), F = a.frame_count();
  std::vector<double> per_frame(F, 0.0);
  detail::parallel_for(F, threads, [&](size_t kb, size_t ke) {
    std::vector<double> R(9 * J);
    for (size_t k = kb; k < ke; ++k) {
      for (size_t j = 0; j < J; ++j) detail::rotation_matrix(tr[k * J + j], &R[9 * j]);
      const float* f = a.frame(k).data();
      double e = 0;
      for (size_t i = 0; i < V; ++i) {
        double p[3] = {0, 0, 0};
        for (int s = 0; s < 4; ++s) {
          double w = skin.weights[4 * i + size_t(s)];
          if (w == 0) continue;
          uint16_t j = skin.bones[4 * i + size_t(s)];
          double y[3];
          detail::apply(&R[9 * j], tr[k * J + j], &a.rest[3 * i], y);
          for (int c = 0; c < 3; ++c) p[c] += w * y[c];
        }
        for (int c = 0; c < 3; ++c) e += (p[c] - f[3 * i + size_t(c)]) * (p[c] - f[3 * i + size_t(c)]);
      }
      per_frame[k] = e;
    }
  }, 1);
  double total = 0;
  for (double e : per_frame) total += e;
  return total;
}

namespace {

// Step (a): every bone's transform in every frame, one bone at a time (Gauss-Seidel), each the
// exact minimiser given the others. Frames are independent, so they run in parallel.
void update_transforms(const MeshAnimation& a, const SkinWeights& skin, size_t J, std::vector<RigidTransform>& tr,
                       int threads) {
  const size_t V = a.vertex_count(), F = a.frame_count();
  // Per bone: the vertices that carry it and their weight.
  std::vector<std::vector<std::pair<uint32_t, double>>> members(J);
  for (size_t i = 0; i < V; ++i)
    for (int s = 0; s < 4; ++s)
      if (skin.weights[4 * i + size_t(s)] > 0) members[skin.bones[4 * i + size_t(s)]].push_back({uint32_t(i), skin.weights[4 * i + size_t(s)]});
  detail::parallel_for(F, threads, [&](size_t kb, size_t ke) {
    std::vector<double> recon(3 * V), R(9 * J);
    for (size_t k = kb; k < ke; ++k) {
      for (size_t j = 0; j < J; ++j) detail::rotation_matrix(tr[k * J + j], &R[9 * j]);
      std::fill(recon.begin(), recon.end(), 0.0);
      for (size_t j = 0; j < J; ++j)
        for (auto [i, w] : members[j]) {
          double y[3];
          detail::apply(&R[9 * j], tr[k * J + j], &a.rest[3 * i], y);
          for (int c = 0; c < 3; ++c) recon[3 * i + size_t(c)] += w * y[c];
        }
      const float* f = a.frame(k).data();
      for (size_t j = 0; j < J; ++j) {
        if (members[j].empty()) continue;
        // min Σ_i ‖w (R v + t) − r‖², r = v_ik − (recon − w (R_old v + t_old)), as a weighted
        // point record: mass w², source v, target r / w (written without the division).
        RigidRecord rec{};
        for (auto [i, w] : members[j]) {
          const float* v = &a.rest[3 * i];
          double old[3], r[3];
          detail::apply(&R[9 * j], tr[k * J + j], v, old);
          for (int c = 0; c < 3; ++c) r[c] = f[3 * i + size_t(c)] - recon[3 * i + size_t(c)] + w * old[c];
          const double w2 = w * w;
          rec.area += w2;
          for (int c = 0; c < 3; ++c) rec.p0[c] += w2 * v[c], rec.pk[c] += w * r[c];
          for (int x = 0; x < 3; ++x)
            for (int y = 0; y < 3; ++y) rec.m[3 * x + y] += w * double(v[x]) * r[y];
          rec.q += w2 * (double(v[0]) * v[0] + double(v[1]) * v[1] + double(v[2]) * v[2]) + r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
        }
        RigidTransform fresh = rigid_transform(rec);
        double Rn[9];
        detail::rotation_matrix(fresh, Rn);
        for (auto [i, w] : members[j]) {
          double old[3], now[3];
          detail::apply(&R[9 * j], tr[k * J + j], &a.rest[3 * i], old);
          detail::apply(Rn, fresh, &a.rest[3 * i], now);
          for (int c = 0; c < 3; ++c) recon[3 * i + size_t(c)] += w * (now[c] - old[c]);
        }
        tr[k * J + j] = fresh;
        std::copy(Rn, Rn + 9, &R[9 * j]);
      }
    }
  }, 1);
}

}  // namespace

Result<RefineReport> refine_rig(const MeshAnimation& a, const std::vector<uint32_t>& labels, size_t J,
                                std::vector<RigidTransform>& tr, SkinWeights& skin, const RefineOptions& o,
                                const ProgressFn& progress) {
  RefineReport report;
  const int threads = o.skinning.threads;
  // Locality validation drops weights, so it is not a minimiser: inside the loop the weights are
  // solved without it (every step then lowers the error), and it runs once at the end.
  SkinningOptions inner = o.skinning;
  inner.enforce_locality = false;
  double current = skinning_squared_error(a, skin, tr, J, threads);
  report.squared_error.push_back(current);
  for (int it = 0; it < o.max_iterations; ++it) {
    if (progress && !progress("refine", double(it) / double(o.max_iterations))) return Error{a.name + ": refinement cancelled"};
    std::vector<RigidTransform> saved_tr = tr;
    SkinWeights saved_skin = skin;
    update_transforms(a, skin, J, tr, threads);
    skin = solve_skin_weights(a, labels, J, tr, inner);
    double next = skinning_squared_error(a, skin, tr, J, threads);
    if (!(next <= current)) {
      // The support search for at most 4 influences is a heuristic, so guard the monotonicity
      // explicitly: keep the better state and stop.
      tr = std::move(saved_tr);
      skin = std::move(saved_skin);
      break;
    }
    report.squared_error.push_back(next);
    report.iterations = it + 1;
    const double gain = current > 0 ? (current - next) / current : 0.0;
    current = next;
    if (gain < o.min_relative_improvement) break;
  }
  report.error_before_locality = current;
  if (o.skinning.enforce_locality && report.iterations > 0) {
    skin = solve_skin_weights(a, labels, J, tr, o.skinning);
    update_transforms(a, skin, J, tr, threads);
    report.squared_error.push_back(skinning_squared_error(a, skin, tr, J, threads));
  }
  if (progress) progress("refine", 1.0);
  return report;
}

}  // namespace ossify::encoder
