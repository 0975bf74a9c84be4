#include "ossify/encoder/joint_attachment.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <optional>
#include <string>

#include "ossify/encoder/refinement.h"
#include "parallel.h"
#include "transform_math.h"

namespace ossify::encoder {
namespace {

// (w, x, y, z) product a ⊗ b, normalised.
std::array<double, 4> quat_product(const std::array<double, 4>& a, const std::array<double, 4>& b) {
  std::array<double, 4> q{a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
                          a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
                          a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
                          a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]};
  const double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  for (double& c : q) c /= n;
  return q;
}

// The tree as the sweep walks it: bone j's subtree is the bones whose preorder index lies in
// [pre[j], end[j]), and moves[j] lists the vertices that some bone of that subtree carries.
struct Tree {
  std::vector<uint32_t> pre, end;
  std::vector<std::vector<uint32_t>> moves;
  bool in_subtree(uint32_t j, uint32_t root_of_subtree) const {
    return pre[j] >= pre[root_of_subtree] && pre[j] < end[root_of_subtree];
  }
};

Tree build_tree(const AttachedJoints& s, const SkinWeights& skin, size_t V, size_t J) {
  Tree t;
  std::vector<std::vector<uint32_t>> kids(J);
  uint32_t root = 0;
  for (uint32_t j = 0; j < J; ++j)
    if (s.parents[j] < 0) root = j;
    else kids[size_t(s.parents[j])].push_back(j);
  t.pre.assign(J, 0), t.end.assign(J, 0);
  uint32_t next = 0;
  std::vector<std::pair<uint32_t, size_t>> stack{{root, 0}};
  t.pre[root] = next++;
  while (!stack.empty()) {
    auto& [j, n] = stack.back();
    if (n < kids[j].size()) {
      const uint32_t c = kids[j][n++];
      t.pre[c] = next++;
      stack.push_back({c, 0});
    } else {
      t.end[j] = next;
      stack.pop_back();
    }
  }
  t.moves.assign(J, {});
  std::vector<uint32_t> stamp(J, uint32_t(-1));
  for (uint32_t i = 0; i < V; ++i)
    for (int u = 0; u < 4; ++u) {
      if (!(skin.weights[4 * size_t(i) + size_t(u)] > 0)) continue;
      for (int32_t b = skin.bones[4 * size_t(i) + size_t(u)]; b >= 0 && stamp[size_t(b)] != i; b = s.parents[size_t(b)]) {
        stamp[size_t(b)] = i;
        t.moves[size_t(b)].push_back(i);
      }
    }
  return t;
}

// The safe step for every frame: each bone in topological order turns its subtree about its joint
// (the root moves everything) by the rigid motion that best maps the vertices' current subtree
// share onto what the other bones leave of the target. That is the exact minimiser over the
// bone's local rotation with everything else fixed, so no sweep raises the error.
void sweep(const MeshAnimation& a, const SkinWeights& skin, const AttachedJoints& s, const Tree& tree, size_t J,
           std::vector<RigidTransform>& tr, int threads) {
  const size_t V = a.vertex_count(), F = a.frame_count();
  detail::parallel_for(F, threads, [&](size_t kb, size_t ke) {
    std::vector<double> y(12 * V), R(9 * J);  // y: each influence's share w_is (R_j v_i + t_j)
    for (size_t k = kb; k < ke; ++k) {
      RigidTransform* g = &tr[k * J];
      for (size_t j = 0; j < J; ++j) detail::rotation_matrix(g[j], &R[9 * j]);
      for (size_t i = 0; i < V; ++i)
        for (int u = 0; u < 4; ++u) {
          const double w = skin.weights[4 * i + size_t(u)];
          double* yi = &y[12 * i + 3 * size_t(u)];
          if (!(w > 0)) {
            yi[0] = yi[1] = yi[2] = 0;
            continue;
          }
          const uint16_t j = skin.bones[4 * i + size_t(u)];
          detail::apply(&R[9 * j], g[j], &a.rest[3 * i], yi);
          for (int c = 0; c < 3; ++c) yi[c] *= w;
        }
      const float* target = a.frame(k).data();
      for (uint32_t b : s.order) {
        const bool root = s.parents[b] < 0;
        double pivot[3] = {0, 0, 0};
        if (!root) detail::apply(&R[9 * b], g[b], &s.joints[3 * size_t(b)], pivot);
        RigidRecord rec{};
        for (uint32_t i : tree.moves[b]) {
          double inside[3] = {0, 0, 0}, rest[3];
          for (int c = 0; c < 3; ++c) rest[c] = target[3 * size_t(i) + size_t(c)];
          for (int u = 0; u < 4; ++u) {
            const double* yi = &y[12 * size_t(i) + 3 * size_t(u)];
            const bool moved = skin.weights[4 * size_t(i) + size_t(u)] > 0 && tree.in_subtree(skin.bones[4 * size_t(i) + size_t(u)], b);
            for (int c = 0; c < 3; ++c) {
              if (moved) inside[c] += yi[c];
              else rest[c] -= yi[c];
            }
          }
          for (int c = 0; c < 3; ++c) inside[c] -= pivot[c], rest[c] -= pivot[c];
          rec.area += 1;
          for (int c = 0; c < 3; ++c) rec.p0[c] += inside[c], rec.pk[c] += rest[c];
          for (int x = 0; x < 3; ++x)
            for (int z = 0; z < 3; ++z) rec.m[3 * x + z] += inside[x] * rest[z];
        }
        if (!(rec.area > 0)) continue;
        if (!root) {
          // About the fixed joint: the pivot-relative covariance alone (p0 = pk = 0 in the record).
          for (int c = 0; c < 3; ++c) rec.p0[c] = rec.pk[c] = 0;
        }
        RigidTransform delta = rigid_transform(rec);
        double dR[9];
        detail::rotation_matrix(delta, dR);
        // In scene coordinates: x -> dR (x − pivot) + pivot + T.
        double dt[3];
        for (int c = 0; c < 3; ++c)
          dt[c] = pivot[c] + delta.translation[size_t(c)] -
                  (dR[3 * c] * pivot[0] + dR[3 * c + 1] * pivot[1] + dR[3 * c + 2] * pivot[2]);
        for (size_t j = 0; j < J; ++j) {
          if (!tree.in_subtree(uint32_t(j), b)) continue;
          const auto& t0 = g[j].translation;
          std::array<double, 3> t1;
          for (int c = 0; c < 3; ++c) t1[size_t(c)] = dR[3 * c] * t0[0] + dR[3 * c + 1] * t0[1] + dR[3 * c + 2] * t0[2] + dt[c];
          g[j].quat = quat_product(delta.quat, g[j].quat);
          g[j].translation = t1;
          detail::rotation_matrix(g[j], &R[9 * j]);
        }
        for (uint32_t i : tree.moves[b])
          for (int u = 0; u < 4; ++u) {
            const double w = skin.weights[4 * size_t(i) + size_t(u)];
            if (!(w > 0) || !tree.in_subtree(skin.bones[4 * size_t(i) + size_t(u)], b)) continue;
            double* yi = &y[12 * size_t(i) + 3 * size_t(u)];
            const double old[3] = {yi[0], yi[1], yi[2]};
            for (int c = 0; c < 3; ++c) yi[c] = dR[3 * c] * old[0] + dR[3 * c + 1] * old[1] + dR[3 * c + 2] * old[2] + w * dt[c];
          }
      }
    }
  }, 1);
}

// The faster step for every frame: top-down, each bone refits its own rotation about the joint
// where its (already refitted) parent now carries it, Horn's problem on its own weighted share of
// the residual, min Σ_i ‖w_i (R (v_i − q) + c) − r_i‖². Its children then follow its new motion
// when their turn comes. A parent's turn moves its children's joints before they refit, so this
// is not an exact minimiser: attach_joints keeps it only when it lowers the error.
void pivot_sweep(const MeshAnimation& a, const SkinWeights& skin, const AttachedJoints& s, size_t J,
                 std::vector<RigidTransform>& tr, int threads) {
  const size_t V = a.vertex_count(), F = a.frame_count();
  std::vector<std::vector<std::pair<uint32_t, int>>> members(J);  // (vertex, influence slot)
  for (uint32_t i = 0; i < V; ++i)
    for (int u = 0; u < 4; ++u)
      if (skin.weights[4 * size_t(i) + size_t(u)] > 0) members[skin.bones[4 * size_t(i) + size_t(u)]].push_back({i, u});
  detail::parallel_for(F, threads, [&](size_t kb, size_t ke) {
    std::vector<double> e(3 * V), R(9 * J);  // e: target minus the whole reconstruction
    for (size_t k = kb; k < ke; ++k) {
      RigidTransform* g = &tr[k * J];
      for (size_t j = 0; j < J; ++j) detail::rotation_matrix(g[j], &R[9 * j]);
      const float* target = a.frame(k).data();
      for (size_t n = 0; n < 3 * V; ++n) e[n] = target[n];
      for (size_t j = 0; j < J; ++j)
        for (auto [i, u] : members[j]) {
          double y[3];
          detail::apply(&R[9 * j], g[j], &a.rest[3 * size_t(i)], y);
          for (int c = 0; c < 3; ++c) e[3 * size_t(i) + size_t(c)] -= skin.weights[4 * size_t(i) + size_t(u)] * y[c];
        }
      for (uint32_t b : s.order) {
        if (members[b].empty() && s.parents[b] < 0) continue;
        const double* q = &s.joints[3 * size_t(b)];
        RigidTransform fresh = g[b];
        double pivot[3] = {0, 0, 0};
        if (s.parents[b] >= 0) {
          const size_t p = size_t(s.parents[b]);
          detail::apply(&R[9 * p], g[p], q, pivot);
        }
        if (!members[b].empty()) {
          // Own share plus residual: r_i = e_i + w_i (R_b v_i + t_b); about the pivot (the root
          // moves freely, so its record keeps the centroids).
          RigidRecord rec{};
          for (auto [i, u] : members[b]) {
            const double w = skin.weights[4 * size_t(i) + size_t(u)];
            const float* v = &a.rest[3 * size_t(i)];
            double own[3], src[3], dst[3];
            detail::apply(&R[9 * b], g[b], v, own);
            for (int c = 0; c < 3; ++c) {
              src[c] = w * (double(v[c]) - (s.parents[b] >= 0 ? q[c] : 0.0));
              dst[c] = e[3 * size_t(i) + size_t(c)] + w * own[c] - w * pivot[c];
            }
            rec.area += w * w;
            for (int c = 0; c < 3; ++c) rec.p0[c] += w * src[c], rec.pk[c] += w * dst[c];
            for (int x = 0; x < 3; ++x)
              for (int z = 0; z < 3; ++z) rec.m[3 * x + z] += src[x] * dst[z];
          }
          if (s.parents[b] >= 0) {
            for (int c = 0; c < 3; ++c) rec.p0[c] = rec.pk[c] = 0;
            rec.area = 1;
          }
          fresh = rigid_transform(rec);
        }
        if (s.parents[b] >= 0) {
          double Rf[9];
          detail::rotation_matrix(fresh, Rf);
          for (int c = 0; c < 3; ++c)
            fresh.translation[size_t(c)] = pivot[c] - (Rf[3 * c] * q[0] + Rf[3 * c + 1] * q[1] + Rf[3 * c + 2] * q[2]);
        }
        double Rn[9];
        detail::rotation_matrix(fresh, Rn);
        for (auto [i, u] : members[b]) {
          const double w = skin.weights[4 * size_t(i) + size_t(u)];
          double before[3], after[3];
          detail::apply(&R[9 * b], g[b], &a.rest[3 * size_t(i)], before);
          detail::apply(Rn, fresh, &a.rest[3 * size_t(i)], after);
          for (int c = 0; c < 3; ++c) e[3 * size_t(i) + size_t(c)] -= w * (after[c] - before[c]);
        }
        g[b] = fresh;
        std::copy(Rn, Rn + 9, &R[9 * b]);
      }
    }
  }, 1);
}

// The joints, with every rotation fixed: moving bone b's joint by δ translates its whole subtree
// by (R_pk − R_bk) δ in frame k (its own translation keeps the joint on the parent, and every
// descendant's follows). Each vertex then moves by W_i (R_pk − R_bk) δ, with W_i its weight on
// the subtree, so δ solves 3x3 normal equations, A = Σ_i W_i² Σ_k D_kᵀD_k against
// Σ_k D_kᵀ Σ_i W_i e_ik (e: the current residual). The damping μ = 1e-3 σ_max keeps a hinge's
// joint from sliding along its axis, where the error barely changes; a damped step of a
// quadratic still lowers it. Bones in topological order, each exact given the others.
void move_joints(const MeshAnimation& a, const SkinWeights& skin, AttachedJoints& s, const Tree& tree, size_t J,
                 std::vector<RigidTransform>& tr, int threads) {
  const size_t F = a.frame_count(), V = a.vertex_count();
  std::vector<double> g(3 * F);
  std::vector<Eigen::Matrix3d> DtD(F);
  // Each bone's box: the rest vertices that carry it. A joint may not leave the box of its two
  // bones (plus 5% of its largest side, as in build_skeleton): where the motion barely fixes a
  // joint, the least squares would otherwise let it fly off at no cost in error.
  std::vector<double> lo(3 * J, 1e300), hi(3 * J, -1e300);
  double mesh_lo[3], mesh_hi[3];
  bounding_box(a.rest, mesh_lo, mesh_hi);
  for (size_t i = 0; i < V; ++i)
    for (int u = 0; u < 4; ++u) {
      if (!(skin.weights[4 * i + size_t(u)] > 0)) continue;
      const size_t j = skin.bones[4 * i + size_t(u)];
      for (int c = 0; c < 3; ++c)
        lo[3 * j + size_t(c)] = std::min(lo[3 * j + size_t(c)], double(a.rest[3 * i + size_t(c)])),
                        hi[3 * j + size_t(c)] = std::max(hi[3 * j + size_t(c)], double(a.rest[3 * i + size_t(c)]));
    }
  for (uint32_t b : s.order) {
    if (s.parents[b] < 0 || tree.moves[b].empty()) continue;
    const size_t p = size_t(s.parents[b]);
    double w2 = 0;
    for (uint32_t i : tree.moves[b]) {
      double W = 0;
      for (int u = 0; u < 4; ++u)
        if (skin.weights[4 * size_t(i) + size_t(u)] > 0 && tree.in_subtree(skin.bones[4 * size_t(i) + size_t(u)], b))
          W += skin.weights[4 * size_t(i) + size_t(u)];
      w2 += W * W;
    }
    detail::parallel_for(F, threads, [&](size_t kb, size_t ke) {
      std::vector<double> R(9 * J);
      for (size_t k = kb; k < ke; ++k) {
        const RigidTransform* x = &tr[k * J];
        for (size_t j = 0; j < J; ++j) detail::rotation_matrix(x[j], &R[9 * j]);
        const float* target = a.frame(k).data();
        double sum[3] = {0, 0, 0};
        for (uint32_t i : tree.moves[b]) {
          double W = 0, e[3];
          for (int c = 0; c < 3; ++c) e[c] = target[3 * size_t(i) + size_t(c)];
          for (int u = 0; u < 4; ++u) {
            const double w = skin.weights[4 * size_t(i) + size_t(u)];
            if (!(w > 0)) continue;
            const uint16_t j = skin.bones[4 * size_t(i) + size_t(u)];
            double y[3];
            detail::apply(&R[9 * j], x[j], &a.rest[3 * size_t(i)], y);
            for (int c = 0; c < 3; ++c) e[c] -= w * y[c];
            if (tree.in_subtree(j, b)) W += w;
          }
          for (int c = 0; c < 3; ++c) sum[c] += W * e[c];
        }
        Eigen::Matrix3d D;
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c) D(r, c) = R[9 * p + 3 * size_t(r) + size_t(c)] - R[9 * size_t(b) + 3 * size_t(r) + size_t(c)];
        DtD[k] = D.transpose() * D;
        const Eigen::Vector3d gk = D.transpose() * Eigen::Vector3d(sum[0], sum[1], sum[2]);
        for (int c = 0; c < 3; ++c) g[3 * k + size_t(c)] = gk(c);
      }
    }, 4);
    Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
    Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
    for (size_t k = 0; k < F; ++k) A += w2 * DtD[k], rhs += Eigen::Vector3d(g[3 * k], g[3 * k + 1], g[3 * k + 2]);
    const double top = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(A, Eigen::EigenvaluesOnly).eigenvalues()(2);
    if (!(top > 0)) continue;
    const Eigen::Vector3d delta = (A + 1e-3 * top * Eigen::Matrix3d::Identity()).ldlt().solve(rhs);
    if (!delta.allFinite()) continue;
    double box_lo[3], box_hi[3], extent = 0;
    for (int c = 0; c < 3; ++c) {
      box_lo[c] = std::min(lo[3 * size_t(b) + size_t(c)], lo[3 * p + size_t(c)]);
      box_hi[c] = std::max(hi[3 * size_t(b) + size_t(c)], hi[3 * p + size_t(c)]);
      extent = std::max(extent, box_hi[c] - box_lo[c]);
    }
    bool inside = true;
    Eigen::Vector3d step = delta;
    for (int c = 0; c < 3; ++c) {
      const double x = s.joints[3 * size_t(b) + size_t(c)] + delta(c);
      if (box_lo[c] <= box_hi[c] && (x < box_lo[c] - 0.05 * extent || x > box_hi[c] + 0.05 * extent)) inside = false;
      // The mesh's own box bounds every joint, as build_skeleton's do: the step stops at its face.
      if (mesh_lo[c] <= mesh_hi[c]) step(c) = std::clamp(x, mesh_lo[c], mesh_hi[c]) - s.joints[3 * size_t(b) + size_t(c)];
    }
    if (!inside) continue;
    for (int c = 0; c < 3; ++c) s.joints[3 * size_t(b) + size_t(c)] += step(c);
    for (size_t k = 0; k < F; ++k) {
      double Rp[9], Rb[9];
      detail::rotation_matrix(tr[k * J + p], Rp);
      detail::rotation_matrix(tr[k * J + b], Rb);
      double d[3];
      for (int r = 0; r < 3; ++r) {
        d[r] = 0;
        for (int c = 0; c < 3; ++c) d[r] += (Rp[3 * r + c] - Rb[3 * r + c]) * step(c);
      }
      for (size_t j = 0; j < J; ++j)
        if (tree.in_subtree(uint32_t(j), b))
          for (int c = 0; c < 3; ++c) tr[k * J + j].translation[size_t(c)] += d[c];
    }
  }
}

// Keeping the rotations: top-down, each child moves only its translation so that its joint sits
// where its parent carries it.
void attach_keeping_rotations(const AttachedJoints& s, size_t J, std::vector<RigidTransform>& tr) {
  const size_t F = tr.size() / J;
  for (size_t k = 0; k < F; ++k)
    for (uint32_t j : s.order) {
      if (s.parents[j] < 0) continue;
      const RigidTransform& p = tr[k * J + size_t(s.parents[j])];
      RigidTransform& x = tr[k * J + j];
      double Rp[9], Rj[9], cp[3], cj[3];
      detail::rotation_matrix(p, Rp);
      detail::rotation_matrix(x, Rj);
      const double* q = &s.joints[3 * size_t(j)];
      detail::apply(Rp, p, q, cp);
      const RigidTransform rotation_only{x.quat, {0, 0, 0}};
      detail::apply(Rj, rotation_only, q, cj);
      for (int c = 0; c < 3; ++c) x.translation[size_t(c)] = cp[c] - cj[c];
    }
}

// Attaches (one of the two ways), then alternates: transforms, joints, weights.
Status alternate_attached(const MeshAnimation& a, std::vector<uint32_t>& labels, size_t J, AttachedJoints& s,
                          std::vector<RigidTransform>& tr, SkinWeights& skin, const SkinningOptions& so, int max_iterations,
                          double min_gain, bool keep_rotations, JointRefitReport& report, const ProgressFn& progress,
                          double progress_from) {
  const int threads = so.threads;
  if (keep_rotations)
    attach_keeping_rotations(s, J, tr);
  else
    pivot_sweep(a, skin, s, J, tr, threads);
  Tree tree = build_tree(s, skin, a.vertex_count(), J);
  double current = skinning_squared_error(a, skin, tr, J, threads);
  report.squared_error.push_back(current);
  const MeshEdges edges = so.enforce_locality ? mesh_edges(a, threads) : MeshEdges{};
  for (int it = 0; it < max_iterations; ++it) {
    if (progress && !progress("attach joints", progress_from + 0.5 * double(it) / double(max_iterations)))
      return Error{a.name + ": joint refit cancelled"};
    const std::vector<RigidTransform> saved = tr;
    const std::vector<double> saved_joints = s.joints;
    // The per-bone step moves far faster, the subtree step is safe: take the first when it helps.
    pivot_sweep(a, skin, s, J, tr, threads);
    double next = skinning_squared_error(a, skin, tr, J, threads);
    if (!(next <= current)) {
      tr = saved;
      sweep(a, skin, s, tree, J, tr, threads);
    }
    {
      // The joints too: fixed joints fit worse (docs/encoder.md).
      const std::vector<double> joints_before = s.joints;
      const std::vector<RigidTransform> before = tr;
      const double e0 = skinning_squared_error(a, skin, tr, J, threads);
      move_joints(a, skin, s, tree, J, tr, threads);
      if (!(skinning_squared_error(a, skin, tr, J, threads) <= e0)) s.joints = joints_before, tr = before;
    }
    next = skinning_squared_error(a, skin, tr, J, threads);
    std::vector<uint32_t> lab = so.enforce_locality ? relabel_triangles(a, skin, J, labels, threads) : labels;
    SkinWeights next_skin = solve_skin_weights(a, lab, J, tr, so, &skin, &edges);
    const double with_weights = skinning_squared_error(a, next_skin, tr, J, threads);
    if (with_weights <= next) {
      skin = std::move(next_skin), labels = std::move(lab), next = with_weights;
      tree = build_tree(s, skin, a.vertex_count(), J);
    }
    if (!(next <= current)) {  // round-off on a converged fit
      tr = saved, s.joints = saved_joints;
      break;
    }
    const double gain = current > 0 ? (current - next) / current : 0.0;
    current = next;
    report.squared_error.push_back(current);
    report.iterations = it + 1;
    if (gain < min_gain) break;
  }
  return {};
}

}  // namespace

Result<JointRefitReport> attach_joints(const MeshAnimation& a, std::vector<uint32_t>& labels, size_t J,
                                       AttachedJoints& s, std::vector<RigidTransform>& tr, SkinWeights& skin,
                                       const SkinningOptions& so, int max_iterations, double min_gain,
                                       const ProgressFn& progress) {
  if (s.parents.size() != J || s.joints.size() != 3 * J || s.order.size() != J || tr.size() % std::max<size_t>(J, 1) != 0)
    return Error{a.name + ": attach_joints needs J parents, J joints and J bones in order"};
  std::vector<char> placed(J, 0);
  size_t roots = 0;
  for (uint32_t j : s.order) {
    if (j >= J || placed[j]) return Error{a.name + ": attach_joints: the bone order is not a permutation"};
    const int32_t p = s.parents[j];
    if (p < 0) ++roots;
    else if (size_t(p) >= J || !placed[size_t(p)]) return Error{a.name + ": attach_joints: a bone comes before its parent"};
    placed[j] = 1;
  }
  if (roots != 1) return Error{a.name + ": attach_joints needs exactly one root, got " + std::to_string(roots)};

  const int threads = so.threads;
  const double free_error = skinning_squared_error(a, skin, tr, J, threads);
  // Two ways to attach, then the same alternation from each; the better end is kept. Refitting
  // each rotation about its joint loses less at first and ends lower on horse-gallop, CesiumMan
  // and Fox Survey; keeping the free rotations ends far lower on Fox Walk and Run (erms 1.40 and
  // 1.18 against 3.11 and 5.42, before joints were kept in their boxes), where the refit twists
  // bones about joints they do not turn on.
  struct State {
    std::vector<uint32_t> labels;
    std::vector<RigidTransform> tr;
    SkinWeights skin;
    AttachedJoints joints;
    JointRefitReport report;
  };
  std::optional<State> best;
  for (bool keep_rotations : {false, true}) {
    State st{labels, tr, skin, s, {}};
    st.report.free_squared_error = free_error;
    auto done = alternate_attached(a, st.labels, J, st.joints, st.tr, st.skin, so, max_iterations, min_gain, keep_rotations,
                                   st.report, progress, keep_rotations ? 0.5 : 0.0);
    if (!done) return Error{done.message()};
    st.report.kept_rotations = keep_rotations;
    if (!best || st.report.squared_error.back() < best->report.squared_error.back()) best = std::move(st);
  }
  labels = std::move(best->labels), tr = std::move(best->tr), skin = std::move(best->skin), s = std::move(best->joints);
  if (progress) progress("attach joints", 1.0);
  return std::move(best->report);
}

double joint_detachment(const AttachedJoints& s, const std::vector<RigidTransform>& tr, size_t J) {
  double worst = 0;
  const size_t F = J ? tr.size() / J : 0;
  for (size_t k = 0; k < F; ++k)
    for (size_t j = 0; j < J && j < s.parents.size(); ++j) {
      if (s.parents[j] < 0) continue;
      double Rj[9], Rp[9], a[3], b[3];
      detail::rotation_matrix(tr[k * J + j], Rj);
      detail::rotation_matrix(tr[k * J + size_t(s.parents[j])], Rp);
      detail::apply(Rj, tr[k * J + j], &s.joints[3 * j], a);
      detail::apply(Rp, tr[k * J + size_t(s.parents[j])], &s.joints[3 * j], b);
      worst = std::max(worst, std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) + (a[2] - b[2]) * (a[2] - b[2])));
    }
  return worst;
}

}  // namespace ossify::encoder
