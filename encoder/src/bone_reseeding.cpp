#include "ossify/encoder/bone_reseeding.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <string_view>

#include "ossify/encoder/face_clustering.h"
#include "transform_math.h"

namespace ossify::encoder {

namespace {

// Σ_k ‖Σ_s w_s (R_jk v_i + t_jk) − v_ik‖² of every vertex (V).
std::vector<double> vertex_residuals(const MeshAnimation& a, const SkinWeights& skin, const std::vector<RigidTransform>& tr,
                                     size_t J) {
  const size_t V = a.vertex_count(), F = a.frame_count();
  std::vector<double> r(V, 0.0), R(9 * J);
  for (size_t k = 0; k < F; ++k) {
    for (size_t j = 0; j < J; ++j) detail::rotation_matrix(tr[k * J + j], &R[9 * j]);
    const float* f = a.frame(k).data();
    for (size_t i = 0; i < V; ++i) {
      double p[3] = {0, 0, 0};
      for (int s = 0; s < 4; ++s) {
        const double w = skin.weights[4 * i + size_t(s)];
        if (w <= 0) continue;
        const size_t j = skin.bones[4 * i + size_t(s)];
        double y[3];
        detail::apply(&R[9 * j], tr[k * J + j], &a.rest[3 * i], y);
        for (int c = 0; c < 3; ++c) p[c] += w * y[c];
      }
      for (int c = 0; c < 3; ++c) r[i] += (p[c] - f[3 * i + size_t(c)]) * (p[c] - f[3 * i + size_t(c)]);
    }
  }
  return r;
}

// The pair of bones (retired, kept) whose motions differ least where they act; none for J < 2 or
// when no two bones share a vertex.
bool redundant_pair(const MeshAnimation& a, const SkinWeights& skin, const std::vector<RigidTransform>& tr, size_t J,
                    uint32_t& retired, uint32_t& kept) {
  const size_t V = a.vertex_count(), F = a.frame_count();
  std::vector<std::array<double, 16>> M(J);  // Σ_i w_ij ṽ ṽᵀ
  for (auto& m : M) m.fill(0.0);
  std::vector<char> shares(J * J, 0);
  for (size_t i = 0; i < V; ++i) {
    const double v[4] = {a.rest[3 * i], a.rest[3 * i + 1], a.rest[3 * i + 2], 1.0};
    for (int s = 0; s < 4; ++s) {
      const double w = skin.weights[4 * i + size_t(s)];
      if (w <= 0) continue;
      const size_t j = skin.bones[4 * i + size_t(s)];
      for (int x = 0; x < 4; ++x)
        for (int y = 0; y < 4; ++y) M[j][size_t(4 * x + y)] += w * v[x] * v[y];
      for (int q = 0; q < 4; ++q)
        if (skin.weights[4 * i + size_t(q)] > 0) shares[j * J + skin.bones[4 * i + size_t(q)]] = 1;
    }
  }
  double best = -1;
  for (size_t x = 0; x < J; ++x)
    for (size_t y = x + 1; y < J; ++y) {
      if (!shares[x * J + y]) continue;
      double cost = 0;
      for (size_t k = 0; k < F; ++k) {
        double Rx[9], Ry[9], D[12];
        detail::rotation_matrix(tr[k * J + x], Rx);
        detail::rotation_matrix(tr[k * J + y], Ry);
        for (int c = 0; c < 3; ++c) {
          for (int q = 0; q < 3; ++q) D[4 * c + q] = Rx[3 * c + q] - Ry[3 * c + q];
          D[4 * c + 3] = tr[k * J + x].translation[size_t(c)] - tr[k * J + y].translation[size_t(c)];
        }
        for (int c = 0; c < 3; ++c)
          for (int p = 0; p < 4; ++p)
            for (int q = 0; q < 4; ++q) cost += D[4 * c + p] * (M[x][size_t(4 * p + q)] + M[y][size_t(4 * p + q)]) * D[4 * c + q];
      }
      if (best < 0 || cost < best) {
        best = cost;
        const bool x_lighter = M[x][15] < M[y][15] || (M[x][15] == M[y][15] && x > y);
        retired = uint32_t(x_lighter ? x : y), kept = uint32_t(x_lighter ? y : x);
      }
    }
  return best >= 0;
}

// The lightest idle bone (idle_bones), or J when there is none. The refinement can starve a bone
// (its triangles keep it as a locality seed, but its neighbours fit them better); retiring it
// costs next to nothing, so a round restarts it before any redundant one.
uint32_t idle_bone(const SkinWeights& skin, size_t J) {
  const std::vector<uint32_t> idle = idle_bones(skin, J);
  return idle.empty() ? uint32_t(J) : idle.front();
}

// Less weight than one vertex carries: the bone does next to nothing.
constexpr double kIdleBoneWeight = 1.0;

// ... or less than this fraction of an average bone's share of the vertices (V / J), when that is
// more. A bone that carries a couple of vertices' weight has no part of its own: it blends at the
// edge of its neighbours', and its joint, which no motion of its own fixes, lands anywhere.
constexpr double kIdleShareFraction = 0.1;

// The bone other than `except` with the most weight over triangle f's three vertices (lowest
// index on ties); `except` itself when no other bone has any.
uint32_t heaviest_bone_of_triangle(const MeshAnimation& a, const SkinWeights& skin, size_t f, uint32_t except) {
  uint32_t bones[12];
  double sums[12];
  int n = 0;
  for (int m = 0; m < 3; ++m) {
    const size_t i = a.triangles[3 * f + size_t(m)];
    for (int s = 0; s < 4; ++s) {
      const double w = skin.weights[4 * i + size_t(s)];
      const uint32_t j = skin.bones[4 * i + size_t(s)];
      if (!(w > 0) || j == except) continue;
      int at = 0;
      while (at < n && bones[at] != j) ++at;
      if (at == n) bones[n] = j, sums[n] = 0, ++n;
      sums[at] += w;
    }
  }
  uint32_t best = except;
  double most = 0;
  for (int x = 0; x < n; ++x)
    if (sums[x] > most || (sums[x] == most && most > 0 && bones[x] < best)) most = sums[x], best = bones[x];
  return best;
}

// The vertices of the breadth-first reach from `seed`, `count` of them at most, in visiting order.
// reseed_bones asks for V / 2J: half a bone's share of the mesh.
std::vector<uint32_t> patch_around(const MeshAnimation& a, uint32_t seed, size_t count) {
  const size_t V = a.vertex_count(), T = a.triangle_count();
  std::vector<uint32_t> begin(V + 1, 0), adj(6 * T);
  for (size_t n = 0; n < 3 * T; ++n) begin[a.triangles[n] + 1] += 2;
  for (size_t i = 0; i < V; ++i) begin[i + 1] += begin[i];
  std::vector<uint32_t> fill(begin.begin(), begin.end() - 1);
  for (size_t f = 0; f < T; ++f)
    for (int m = 0; m < 3; ++m) {
      const uint32_t u = a.triangles[3 * f + size_t(m)];
      adj[fill[u]++] = a.triangles[3 * f + size_t((m + 1) % 3)];
      adj[fill[u]++] = a.triangles[3 * f + size_t((m + 2) % 3)];
    }
  std::vector<char> seen(V, 0);
  std::vector<uint32_t> out{seed};
  seen[seed] = 1;
  for (size_t head = 0; head < out.size() && out.size() < count; ++head)
    for (uint32_t n = begin[out[head]]; n < begin[out[head] + 1] && out.size() < count; ++n)
      if (!seen[adj[n]]) seen[adj[n]] = 1, out.push_back(adj[n]);
  return out;
}

// The rigid motion of a set of vertices in every frame (F), fitted on centred coordinates.
std::vector<RigidTransform> patch_motion(const MeshAnimation& a, const std::vector<uint32_t>& patch) {
  const size_t F = a.frame_count();
  const double n = double(patch.size());
  double c0[3] = {0, 0, 0};
  for (uint32_t i : patch)
    for (int c = 0; c < 3; ++c) c0[c] += a.rest[3 * i + size_t(c)] / n;
  std::vector<RigidTransform> out(F);
  for (size_t k = 0; k < F; ++k) {
    const float* f = a.frame(k).data();
    double ck[3] = {0, 0, 0};
    for (uint32_t i : patch)
      for (int c = 0; c < 3; ++c) ck[c] += f[3 * i + size_t(c)] / n;
    RigidRecord rec{};
    rec.area = n;
    for (uint32_t i : patch) {
      double p[3], q[3];
      for (int c = 0; c < 3; ++c) p[c] = a.rest[3 * i + size_t(c)] - c0[c], q[c] = f[3 * i + size_t(c)] - ck[c];
      for (int c = 0; c < 3; ++c) rec.p0[c] += p[c], rec.pk[c] += q[c];
      for (int x = 0; x < 3; ++x)
        for (int y = 0; y < 3; ++y) rec.m[3 * x + y] += p[x] * q[y];
    }
    out[k] = detail::uncentred(rigid_transform(rec), c0, ck);
  }
  return out;
}

// The triangles labelled `bone` (at least two) split in two by the clustering's own merges
// (cluster_faces on them alone, down to two clusters): each half's triangles and its rigid motion
// (F). Nothing when the bone has fewer than two triangles.
struct BoneSplit {
  std::vector<uint32_t> half[2];
  std::vector<RigidTransform> motion[2];
};
std::optional<BoneSplit> split_bone(const MeshAnimation& a, const std::vector<uint32_t>& labels, uint32_t bone, int threads) {
  const size_t V = a.vertex_count(), F = a.frame_count(), T = a.triangle_count();
  std::vector<uint32_t> tris;
  for (size_t f = 0; f < T; ++f)
    if (labels[f] == bone) tris.push_back(uint32_t(f));
  if (tris.size() < 2) return std::nullopt;
  // The bone's triangles over their own vertices.
  std::vector<uint32_t> local(V, ~0u), used;
  MeshAnimation sub;
  sub.name = a.name;
  sub.triangles.reserve(3 * tris.size());
  for (uint32_t f : tris)
    for (int m = 0; m < 3; ++m) {
      const uint32_t i = a.triangles[3 * f + size_t(m)];
      if (local[i] == ~0u) local[i] = uint32_t(used.size()), used.push_back(i);
      sub.triangles.push_back(local[i]);
    }
  const size_t n = used.size();
  sub.rest.resize(3 * n);
  sub.frames.resize(3 * n * F);
  for (size_t x = 0; x < n; ++x)
    for (int c = 0; c < 3; ++c) {
      sub.rest[3 * x + size_t(c)] = a.rest[3 * used[x] + size_t(c)];
      for (size_t k = 0; k < F; ++k) sub.frames[(k * n + x) * 3 + size_t(c)] = a.frame(k)[3 * used[x] + size_t(c)];
    }
  ClusteringOptions co;
  co.target_clusters = 2;
  co.threads = threads;
  auto split = cluster_faces(sub, co);
  if (!split || split->errors.size() != 2) return std::nullopt;
  BoneSplit out;
  for (size_t x = 0; x < tris.size(); ++x) out.half[split->labels[x]].push_back(tris[x]);
  for (int h = 0; h < 2; ++h) {
    out.motion[h].resize(F);
    for (size_t k = 0; k < F; ++k) out.motion[h][k] = split->transforms[2 * k + size_t(h)];
  }
  return out;
}

}  // namespace

std::vector<uint32_t> idle_bones(const SkinWeights& skin, size_t J) {
  std::vector<double> carried(J, 0);  // Σ_i w_ij
  for (size_t x = 0; x < skin.weights.size(); ++x)
    if (skin.weights[x] > 0) carried[skin.bones[x]] += skin.weights[x];
  const double bound = std::max(kIdleBoneWeight, kIdleShareFraction * double(skin.weights.size() / 4) / double(std::max<size_t>(J, 1)));
  std::vector<uint32_t> idle;
  for (size_t j = 0; j < J; ++j)
    if (carried[j] < bound) idle.push_back(uint32_t(j));
  std::stable_sort(idle.begin(), idle.end(), [&](uint32_t x, uint32_t y) { return carried[x] < carried[y]; });
  return idle;
}

Result<ReseedReport> reseed_bones(const MeshAnimation& a, std::vector<uint32_t>& labels, size_t J,
                                  std::vector<RigidTransform>& tr, SkinWeights& skin, const ReseedOptions& o,
                                  const ProgressFn& progress) {
  ReseedReport report;
  const size_t V = a.vertex_count(), F = a.frame_count(), T = a.triangle_count();
  std::vector<char> tried(V, 0);       // vertices of the patches of rounds that did not help
  std::vector<char> tried_split(J, 0);  // bones whose split did not help since the last kept round
  double current = skinning_squared_error(a, skin, tr, J, o.refine.skinning.threads);
  report.squared_error.push_back(current);
  if (J < 2 || V == 0) return report;
  for (int round = 0; round < o.max_rounds && (o.max_kept_rounds <= 0 || report.rounds_kept < o.max_kept_rounds); ++round) {
    if (o.stop_at_error > 0 && current <= o.stop_at_error) break;
    if (progress && !progress("reseed", double(round) / double(o.max_rounds))) return Error{a.name + ": bone re-seeding cancelled"};
    uint32_t retired = 0, kept = 0;
    const uint32_t idle = idle_bone(skin, J);
    if (idle < J)
      retired = idle;
    else if (o.idle_only || !redundant_pair(a, skin, tr, J, retired, kept))
      break;
    ++report.rounds_tried;
    const std::vector<double> residual = vertex_residuals(a, skin, tr, J);
    std::vector<uint32_t> next_labels = labels;
    for (size_t f = 0; f < T; ++f)
      if (next_labels[f] == retired) next_labels[f] = idle < J ? heaviest_bone_of_triangle(a, skin, f, retired) : kept;
    std::vector<RigidTransform> next_tr = tr;

    // A redundant bone goes to the worse-fitted half of the worst-fitted bone that splits.
    uint32_t split_of = uint32_t(J);
    if (idle == J && o.split_worst_bone) {
      std::vector<double> bone_residual(J, 0.0);  // Σ_i w_ij r_i
      for (size_t x = 0; x < skin.weights.size(); ++x)
        if (skin.weights[x] > 0) bone_residual[skin.bones[x]] += skin.weights[x] * residual[x / 4];
      std::vector<uint32_t> order;
      for (uint32_t j = 0; j < J; ++j)
        if (j != retired && !tried_split[j]) order.push_back(j);
      std::stable_sort(order.begin(), order.end(), [&](uint32_t x, uint32_t y) { return bone_residual[x] > bone_residual[y]; });
      for (uint32_t j : order) {
        std::optional<BoneSplit> split = split_bone(a, next_labels, j, o.refine.skinning.threads);
        if (!split) {
          tried_split[j] = 1;
          continue;
        }
        double fit[2] = {0, 0};  // each half under the bone's own motion
        for (int h = 0; h < 2; ++h)
          for (uint32_t f : split->half[h]) fit[h] += triangle_error(a, f, tr, J, j);
        const int moved = fit[1] > fit[0] ? 1 : 0;
        for (uint32_t f : split->half[moved]) next_labels[f] = retired;
        for (size_t k = 0; k < F; ++k) next_tr[k * J + retired] = split->motion[moved][k];
        split_of = j;
        break;
      }
    }
    std::vector<uint32_t> patch;
    if (split_of == J) {
      std::vector<double> open = residual;
      for (size_t i = 0; i < V; ++i)
        if (tried[i]) open[i] = -1;
      const uint32_t worst = uint32_t(std::max_element(open.begin(), open.end()) - open.begin());
      if (open[worst] < 0) break;
      patch = patch_around(a, worst, std::max<size_t>(4, V / (2 * J)));
      std::vector<char> in_patch(V, 0);
      for (uint32_t i : patch) in_patch[i] = 1;
      size_t taken = 0;
      for (size_t f = 0; f < T; ++f)
        if (in_patch[a.triangles[3 * f]] && in_patch[a.triangles[3 * f + 1]] && in_patch[a.triangles[3 * f + 2]])
          next_labels[f] = retired, ++taken;
      if (taken == 0)
        for (size_t f = 0; f < T; ++f)
          for (int m = 0; m < 3; ++m)
            if (a.triangles[3 * f + size_t(m)] == worst) next_labels[f] = retired;
      const std::vector<RigidTransform> motion = patch_motion(a, patch);
      for (size_t k = 0; k < F; ++k) next_tr[k * J + retired] = motion[k];
    }
    SkinWeights next_skin = solve_skin_weights(a, next_labels, J, next_tr, o.refine.skinning);
    // The round's refinement reports as part of this stage, so that a cancel stops it too.
    const ProgressFn within = [&](std::string_view, double f) {
      return !progress || progress("reseed", (double(round) + f) / double(o.max_rounds));
    };
    RefineOptions trial = o.refine;
    if (o.trial_iterations > 0) trial.max_iterations = std::min(trial.max_iterations, o.trial_iterations);
    if (o.free_phase_trials && trial.skinning.enforce_locality && !trial.thorough) trial.free_phase_iterations = trial.max_iterations;
    auto rep = refine_rig(a, next_labels, J, next_tr, next_skin, trial, within);
    if (!rep) return rep.error();
    const double next = rep->squared_error.back();
    if (!(next < current * (1.0 - o.min_relative_gain))) {
      if (split_of < J) tried_split[split_of] = 1;
      for (uint32_t i : patch) tried[i] = 1;
      continue;
    }
    std::fill(tried_split.begin(), tried_split.end(), 0);
    labels = std::move(next_labels), tr = std::move(next_tr), skin = std::move(next_skin);
    current = next;
    report.squared_error.push_back(current);
    report.restarted.push_back(retired);
    ++report.rounds_kept;
  }
  if (report.rounds_kept > 0 && o.trial_iterations > 0 && o.trial_iterations < o.refine.max_iterations && !o.finish)
    report.finished = false;
  else if (report.rounds_kept > 0 && o.trial_iterations > 0 && o.trial_iterations < o.refine.max_iterations) {
    const ProgressFn last = [&](std::string_view, double f) { return !progress || progress("reseed", 1.0 - 0.01 * (1.0 - f)); };
    auto rep = refine_rig(a, labels, J, tr, skin, o.refine, last);
    if (!rep) return rep.error();
    // A full refinement never ends above where it started.
    current = rep->squared_error.back();
    report.squared_error.back() = current;
  }
  if (progress) progress("reseed", 1.0);
  return report;
}

}  // namespace ossify::encoder
