#include "ossify/encoder/skeleton.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <numeric>

#include "transform_math.h"

namespace ossify::encoder {

std::array<double, 3> solve_joint(const std::vector<RigidTransform>& tr, size_t J, uint32_t a, uint32_t b,
                                  const std::array<double, 3>& prior, double reg) {
  const size_t F = tr.size() / J;
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
  for (size_t k = 0; k < F; ++k) {
    double Ra[9], Rb[9];
    detail::rotation_matrix(tr[k * J + a], Ra);
    detail::rotation_matrix(tr[k * J + b], Rb);
    Eigen::Matrix3d D;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) D(r, c) = Ra[3 * r + c] - Rb[3 * r + c];
    Eigen::Vector3d t;
    for (int c = 0; c < 3; ++c) t(c) = tr[k * J + a].translation[size_t(c)] - tr[k * J + b].translation[size_t(c)];
    S += D.transpose() * D;
    rhs -= D.transpose() * t;
  }
  // In S's eigenbasis the least-squares step from the prior ĉ splits into independent directions.
  // Each keeps the fraction σ²/(σ² + λ²) of its step, λ = reg · σ_max: a direction the motion
  // determines (σ near σ_max) keeps its exact solution to within (reg)², one it barely determines
  // (a hinge axis, a joint that hardly moves) falls back to ĉ. Plain Tikhonov (S + λI) biases the
  // well-determined directions by λ/σ instead, which is why this filter is sharper.
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(S);
  const double top = std::max(eig.eigenvalues()(2), 0.0);
  const double lambda = reg * top + 1e-300;
  const Eigen::Vector3d c(prior[0], prior[1], prior[2]);
  const Eigen::Vector3d g = eig.eigenvectors().transpose() * (rhs - S * c);
  Eigen::Vector3d step = Eigen::Vector3d::Zero();
  for (int i = 0; i < 3; ++i) {
    const double sigma = std::max(eig.eigenvalues()(i), 0.0);
    if (sigma <= 1e-14 * top || sigma <= 0) continue;  // nothing moves that way: the prior decides
    step(i) = sigma / (sigma * sigma + lambda * lambda) * g(i);  // = (σ²/(σ²+λ²)) · g/σ
  }
  const Eigen::Vector3d q = c + eig.eigenvectors() * step;
  return {q(0), q(1), q(2)};
}

double pivot_mismatch(const std::vector<RigidTransform>& tr, size_t J, uint32_t a, uint32_t b, const std::array<double, 3>& prior,
                      double reg) {
  const size_t F = J > 0 ? tr.size() / J : 0;
  if (F == 0) return 0;
  const std::array<double, 3> q = solve_joint(tr, J, a, b, prior, reg);
  double sum = 0;
  for (size_t k = 0; k < F; ++k) {
    double Ra[9], Rb[9];
    detail::rotation_matrix(tr[k * J + a], Ra);
    detail::rotation_matrix(tr[k * J + b], Rb);
    for (int r = 0; r < 3; ++r) {
      double d = tr[k * J + a].translation[size_t(r)] - tr[k * J + b].translation[size_t(r)];
      for (int c = 0; c < 3; ++c) d += (Ra[3 * r + c] - Rb[3 * r + c]) * q[size_t(c)];
      sum += d * d;
    }
  }
  return std::sqrt(sum / double(F));
}

namespace {

// ε, the floor under the pivot mismatch m (a fraction of the rest diagonal) in a shared edge's
// weight α / (m² + ε²): bones that barely move against each other match at any point, and their
// shared skin then decides.
constexpr double kPivotMismatchFloor = 1e-3;

// Per pair of bones that share a vertex (key min·J + max, sorted): Σ_i min(w_ia, w_ib) and that
// weighting of the rest positions, the prior ĉ of the pair's joint.
struct PairPrior {
  uint64_t key;
  double weight;
  double sum[3];
};
std::vector<PairPrior> shared_vertex_priors(const MeshAnimation& a, const SkinWeights& skin, size_t J) {
  std::vector<PairPrior> all;
  const size_t V = a.vertex_count();
  for (size_t i = 0; i < V; ++i)
    for (int x = 0; x < 4; ++x)
      for (int y = x + 1; y < 4; ++y) {
        const double wx = skin.weights[4 * i + size_t(x)], wy = skin.weights[4 * i + size_t(y)];
        const uint32_t bx = skin.bones[4 * i + size_t(x)], by = skin.bones[4 * i + size_t(y)];
        if (!(wx > 0) || !(wy > 0) || bx == by) continue;
        const double w = std::min(wx, wy);
        PairPrior p{uint64_t(std::min(bx, by)) * J + std::max(bx, by), w, {}};
        for (int c = 0; c < 3; ++c) p.sum[c] = w * a.rest[3 * i + size_t(c)];
        all.push_back(p);
      }
  // A stable sort, so that each pair sums its vertices in index order.
  std::stable_sort(all.begin(), all.end(), [](const PairPrior& p, const PairPrior& q) { return p.key < q.key; });
  std::vector<PairPrior> out;
  for (const PairPrior& p : all) {
    if (out.empty() || out.back().key != p.key) {
      out.push_back(p);
      continue;
    }
    out.back().weight += p.weight;
    for (int c = 0; c < 3; ++c) out.back().sum[c] += p.sum[c];
  }
  return out;
}

}  // namespace

Skeleton build_skeleton(const MeshAnimation& a, const SkinWeights& skin, size_t J, const std::vector<RigidTransform>& tr,
                        const SkeletonOptions& o) {
  const size_t V = a.vertex_count();
  Skeleton s;
  // Bone centroids.
  std::vector<std::array<double, 3>> centroid(J, {0, 0, 0});
  std::vector<double> mass(J, 0.0);
  for (size_t i = 0; i < V; ++i)
    for (int k = 0; k < 4; ++k) {
      double w = skin.weights[4 * i + size_t(k)];
      if (w <= 0) continue;
      uint16_t j = skin.bones[4 * i + size_t(k)];
      for (int c = 0; c < 3; ++c) centroid[j][size_t(c)] += w * a.rest[3 * i + size_t(c)];
      mass[j] += w;
    }
  for (size_t j = 0; j < J; ++j)
    for (double& c : centroid[j]) c = mass[j] > 0 ? c / mass[j] : 0.0;

  // Connectivity: for every vertex, α_j onto edge (heaviest bone, j); then the maximum spanning tree.
  std::vector<double> edge(J * J, 0.0);
  for (size_t i = 0; i < V; ++i) {
    int top = 0;
    for (int k = 1; k < 4; ++k)
      if (skin.weights[4 * i + size_t(k)] > skin.weights[4 * i + size_t(top)]) top = k;
    const uint16_t m = skin.bones[4 * i + size_t(top)];
    for (int k = 0; k < 4; ++k) {
      double w = skin.weights[4 * i + size_t(k)];
      uint16_t j = skin.bones[4 * i + size_t(k)];
      if (k == top || w <= 0 || j == m) continue;
      edge[size_t(std::min(m, j)) * J + std::max(m, j)] += w;
    }
  }
  // Beyond the paper: a shared edge's weight is divided by how far its two bones' motions are from
  // turning about one point (pivot_mismatch at the joint they would get), so that of the bones a
  // part shares skin with, it hangs from the one it articulates against. On CesiumMan the arms
  // share more skin with the neck and head bone than with the torso, but turn about the shoulders
  // relative to the torso (tests/test_skinning.cpp, Skeleton.ParentIsTheBoneItTurnsAbout).
  const std::vector<PairPrior> priors = shared_vertex_priors(a, skin, J);
  const double diag = bounding_box_diagonal(a.rest);
  auto shared_prior = [&](uint32_t x, uint32_t y) -> const PairPrior* {
    const uint64_t key = uint64_t(std::min(x, y)) * J + std::max(x, y);
    auto it = std::lower_bound(priors.begin(), priors.end(), key, [](const PairPrior& p, uint64_t k) { return p.key < k; });
    return it != priors.end() && it->key == key && it->weight > 0 ? &*it : nullptr;
  };
  auto prior_of = [&](uint32_t x, uint32_t y) {
    std::array<double, 3> c{};
    const PairPrior* sp = shared_prior(x, y);
    for (int d = 0; d < 3; ++d) c[size_t(d)] = sp ? sp->sum[d] / sp->weight : 0.5 * (centroid[x][size_t(d)] + centroid[y][size_t(d)]);
    return c;
  };
  struct E { double w; uint32_t x, y; bool shared; };
  std::vector<E> edges;
  for (uint32_t x = 0; x < J; ++x)
    for (uint32_t y = x + 1; y < J; ++y) {
      if (edge[x * J + y] > 0) {
        const double m = diag > 0 ? pivot_mismatch(tr, J, x, y, prior_of(x, y), o.joint_regularization) / diag : 0.0;
        edges.push_back({edge[x * J + y] / (m * m + kPivotMismatchFloor * kPivotMismatchFloor), x, y, true});
      } else {
        // Bones that share no vertex: a fallback edge, ranked below every shared one, preferring
        // the nearest centroids.
        double d = 0;
        for (int c = 0; c < 3; ++c) d += (centroid[x][size_t(c)] - centroid[y][size_t(c)]) * (centroid[x][size_t(c)] - centroid[y][size_t(c)]);
        edges.push_back({-d, x, y, false});
      }
    }
  std::sort(edges.begin(), edges.end(), [](const E& p, const E& q) {
    if (p.shared != q.shared) return p.shared;
    if (p.w != q.w) return p.w > q.w;
    return std::tie(p.x, p.y) < std::tie(q.x, q.y);
  });
  std::vector<uint32_t> uf(J);
  std::iota(uf.begin(), uf.end(), 0u);
  auto find = [&](uint32_t x) { while (uf[x] != x) x = uf[x] = uf[uf[x]]; return x; };
  std::vector<std::vector<uint32_t>> tree(J);
  for (const E& e : edges) {
    uint32_t rx = find(e.x), ry = find(e.y);
    if (rx == ry) continue;
    uf[rx] = ry;
    tree[e.x].push_back(e.y);
    tree[e.y].push_back(e.x);
    if (!e.shared) ++s.joined_components;
  }

  // Root: nearest the area-weighted centroid of the rest surface.
  std::array<double, 3> com{0, 0, 0};
  double area = 0;
  for (size_t t = 0; t < a.triangle_count(); ++t) {
    const float* p[3] = {&a.rest[3 * a.triangles[3 * t]], &a.rest[3 * a.triangles[3 * t + 1]], &a.rest[3 * a.triangles[3 * t + 2]]};
    Eigen::Vector3d A(p[0][0], p[0][1], p[0][2]), B(p[1][0], p[1][1], p[1][2]), C(p[2][0], p[2][1], p[2][2]);
    double ar = 0.5 * (B - A).cross(C - A).norm();
    Eigen::Vector3d m = (A + B + C) / 3.0;
    for (int c = 0; c < 3; ++c) com[size_t(c)] += ar * m(c);
    area += ar;
  }
  for (double& c : com) c /= std::max(area, 1e-300);
  double best = -1;
  for (uint32_t j = 0; j < J; ++j) {
    if (mass[j] <= 0 && J > 1) continue;
    double d = 0;
    for (int c = 0; c < 3; ++c) d += (centroid[j][size_t(c)] - com[size_t(c)]) * (centroid[j][size_t(c)] - com[size_t(c)]);
    if (best < 0 || d < best) best = d, s.root = j;
  }

  // Orient breadth-first from the root.
  s.parents.assign(J, -1);
  s.joints.assign(3 * J, 0.0);
  std::vector<char> seen(J, 0);
  s.order.push_back(s.root);
  seen[s.root] = 1;
  for (size_t n = 0; n < s.order.size(); ++n) {
    uint32_t x = s.order[n];
    std::vector<uint32_t> kids = tree[x];
    std::sort(kids.begin(), kids.end());
    for (uint32_t y : kids)
      if (!seen[y]) seen[y] = 1, s.parents[y] = int32_t(x), s.order.push_back(y);
  }

  // Joints, with the prior ĉ: the centroid of vertices carrying both bones, weighted by min(α_a, α_b).
  double mesh_lo[3], mesh_hi[3];
  bounding_box(a.rest, mesh_lo, mesh_hi);
  for (uint32_t j = 0; j < J; ++j) {
    if (s.parents[j] < 0) {
      for (int c = 0; c < 3; ++c) s.joints[3 * j + size_t(c)] = centroid[j][size_t(c)];
      continue;
    }
    const uint32_t p = uint32_t(s.parents[j]);
    std::array<double, 3> prior{0, 0, 0};
    if (const PairPrior* sp = shared_prior(j, p)) {
      for (int c = 0; c < 3; ++c) prior[size_t(c)] = sp->sum[c] / sp->weight;
    } else {
      // No shared vertex: midway between the closest vertices dominated by each bone.
      double bd = -1;
      std::array<double, 3> pa = centroid[j], pb = centroid[p];
      std::vector<size_t> va, vb;
      for (size_t i = 0; i < V; ++i) {
        if (skin.weights[4 * i] <= 0) continue;
        if (skin.bones[4 * i] == j) va.push_back(i);
        if (skin.bones[4 * i] == p) vb.push_back(i);
      }
      for (size_t x : va)
        for (size_t y : vb) {
          double d = 0;
          for (int c = 0; c < 3; ++c) d += (double(a.rest[3 * x + size_t(c)]) - a.rest[3 * y + size_t(c)]) * (double(a.rest[3 * x + size_t(c)]) - a.rest[3 * y + size_t(c)]);
          if (bd < 0 || d < bd) {
            bd = d;
            for (int c = 0; c < 3; ++c) pa[size_t(c)] = a.rest[3 * x + size_t(c)], pb[size_t(c)] = a.rest[3 * y + size_t(c)];
          }
        }
      for (int c = 0; c < 3; ++c) prior[size_t(c)] = 0.5 * (pa[size_t(c)] + pb[size_t(c)]);
    }
    // A joint outside the box of the two bones' vertices is one the motion does not determine
    // (nearly parallel motion, a noisy fit): strengthen the prior until it comes inside.
    double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
    for (size_t i = 0; i < V; ++i)
      for (int k = 0; k < 4; ++k) {
        uint16_t b = skin.bones[4 * i + size_t(k)];
        if (skin.weights[4 * i + size_t(k)] <= 0 || (b != j && b != p)) continue;
        for (int c = 0; c < 3; ++c) lo[c] = std::min(lo[c], double(a.rest[3 * i + size_t(c)])), hi[c] = std::max(hi[c], double(a.rest[3 * i + size_t(c)]));
      }
    // The box gets a margin of 5% of its largest side: a flat part has a box of zero thickness,
    // and a joint computed in its plane is off it by round-off.
    double extent = 0;
    for (int c = 0; c < 3; ++c) extent = std::max(extent, hi[c] - lo[c]);
    for (int c = 0; c < 3; ++c) lo[c] -= 0.05 * extent, hi[c] += 0.05 * extent;
    double reg = o.joint_regularization;
    std::array<double, 3> q = solve_joint(tr, J, j, p, prior, reg);
    auto inside = [&](const std::array<double, 3>& x) {
      for (int c = 0; c < 3; ++c)
        if (lo[c] <= hi[c] && (x[size_t(c)] < lo[c] || x[size_t(c)] > hi[c])) return false;
      return true;
    };
    for (int n = 0; n < 8 && !inside(q); ++n) {
      reg *= 10;
      q = solve_joint(tr, J, j, p, prior, reg);
      ++s.regularized_joints;
    }
    if (!inside(q)) q = prior;
    // And never outside the mesh's own box: the margin above can reach past it where a bone ends
    // at the surface (a hoof). Clamped, not regularised, because a flat mesh has a box of zero
    // thickness, which a joint computed in its plane misses by round-off.
    for (int c = 0; c < 3; ++c)
      if (mesh_lo[c] <= mesh_hi[c]) q[size_t(c)] = std::clamp(q[size_t(c)], mesh_lo[c], mesh_hi[c]);
    for (int c = 0; c < 3; ++c) s.joints[3 * j + size_t(c)] = q[size_t(c)];
  }
  return s;
}

}  // namespace ossify::encoder
