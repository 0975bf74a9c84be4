#include "ossify/encoder/skin_weights.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <numeric>

#include "parallel.h"
#include "transform_math.h"

namespace ossify::encoder {

namespace {

double objective(const std::vector<double>& G, const std::vector<double>& h, size_t n, const std::vector<double>& w) {
  double e = 0;
  for (size_t a = 0; a < n; ++a) {
    if (w[a] == 0) continue;
    double s = 0;
    for (size_t b = 0; b < n; ++b) s += G[a * n + b] * w[b];
    e += w[a] * (s - 2 * h[a]);
  }
  return e;
}

// The active set's KKT systems have at most a few dozen unknowns: keep them, and the QR
// factorisation's workspace, on the stack (heap traffic cost more than the solves).
using SmallMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 32, 32>;
using SmallVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 32, 1>;

}  // namespace

std::vector<double> solve_simplex_least_squares(const std::vector<double>& G, const std::vector<double>& h, size_t n,
                                                const std::vector<char>& allowed) {
  std::vector<double> w(n, 0.0);
  // Start at the best allowed vertex of the simplex (a single bone).
  size_t start = n;
  double best = 0;
  for (size_t j = 0; j < n; ++j) {
    if (!allowed[j]) continue;
    double e = G[j * n + j] - 2 * h[j];
    if (start == n || e < best) best = e, start = j;
  }
  if (start == n) return w;
  w[start] = 1;
  std::vector<size_t> P = {start};
  double trace = 0;
  for (size_t j = 0; j < n; ++j) trace += G[j * n + j];
  const double ridge = 1e-13 * (trace / double(n) + 1e-300);
  const double tol = 1e-12 * (trace / double(n) + 1e-300);
  for (int iter = 0; iter < 100; ++iter) {
    // Equality-constrained minimum on P: [G_PP 1; 1ᵀ 0][z; μ] = [h_P; 1].
    const size_t p = P.size();
    if (p + 1 > 32) break;  // far more free bones than any skin keeps; the current w stands
    SmallMatrix K = SmallMatrix::Zero(Eigen::Index(p + 1), Eigen::Index(p + 1));
    SmallVector rhs(Eigen::Index(p + 1));
    for (size_t a = 0; a < p; ++a) {
      for (size_t b = 0; b < p; ++b) K(Eigen::Index(a), Eigen::Index(b)) = G[P[a] * n + P[b]];
      K(Eigen::Index(a), Eigen::Index(a)) += ridge;  // two bones with identical motion make G_PP singular
      K(Eigen::Index(a), Eigen::Index(p)) = K(Eigen::Index(p), Eigen::Index(a)) = 1;
      rhs(Eigen::Index(a)) = h[P[a]];
    }
    rhs(Eigen::Index(p)) = 1;
    const SmallVector z = K.colPivHouseholderQr().solve(rhs);
    bool feasible = true;
    for (size_t a = 0; a < p; ++a) feasible &= z(Eigen::Index(a)) > 0;
    if (feasible) {
      for (size_t a = 0; a < p; ++a) w[P[a]] = z(Eigen::Index(a));
      // KKT: with g = G w − h, every free index has g = ν; add the most violating bound index.
      std::vector<double> g(n);
      for (size_t a = 0; a < n; ++a) {
        double s = 0;
        for (size_t b = 0; b < n; ++b) s += G[a * n + b] * w[b];
        g[a] = s - h[a];
      }
      double nu = 0;
      for (size_t a : P) nu += g[a];
      nu /= double(p);
      size_t add = n;
      double most = -tol;
      for (size_t j = 0; j < n; ++j) {
        if (!allowed[j] || w[j] > 0) continue;
        if (g[j] - nu < most) most = g[j] - nu, add = j;
      }
      if (add == n) break;
      P.push_back(add);
      continue;
    }
    // Step from w toward z until the first free weight reaches zero, and fix it there.
    double alpha = 1;
    for (size_t a = 0; a < p; ++a) {
      double za = z(Eigen::Index(a)), wa = w[P[a]];
      if (za <= 0) alpha = std::min(alpha, wa / (wa - za));
    }
    for (size_t a = 0; a < p; ++a) w[P[a]] += alpha * (z(Eigen::Index(a)) - w[P[a]]);
    std::vector<size_t> keep;
    for (size_t a : P)
      if (w[a] > 1e-14) keep.push_back(a);
      else w[a] = 0;
    if (keep.empty()) {  // cannot happen with Σ w = 1, but never return an empty support
      keep.push_back(start);
      w.assign(n, 0.0);
      w[start] = 1;
    }
    P = keep;
  }
  double s = 0;
  for (double x : w) s += std::max(0.0, x);
  for (double& x : w) x = s > 0 ? std::max(0.0, x) / s : 0.0;
  return w;
}

namespace {

struct Topology {
  std::vector<std::vector<uint32_t>> vertex_bones;    // bones of the triangles around each vertex
  std::vector<std::vector<uint32_t>> bone_neighbours; // cluster adjacency
  std::vector<std::vector<uint32_t>> vertex_adj;      // mesh edges
};

Topology build_topology(const MeshAnimation& a, const std::vector<uint32_t>& labels, size_t J) {
  Topology t;
  const size_t V = a.vertex_count(), T = a.triangle_count();
  t.vertex_bones.resize(V);
  t.vertex_adj.resize(V);
  t.bone_neighbours.resize(J);
  for (size_t f = 0; f < T; ++f)
    for (int m = 0; m < 3; ++m) {
      uint32_t v = a.triangles[3 * f + size_t(m)], u = a.triangles[3 * f + size_t((m + 1) % 3)];
      t.vertex_bones[v].push_back(labels[f]);
      if (u != v) t.vertex_adj[v].push_back(u), t.vertex_adj[u].push_back(v);
    }
  for (size_t v = 0; v < V; ++v) {
    auto& b = t.vertex_bones[v];
    std::sort(b.begin(), b.end());
    b.erase(std::unique(b.begin(), b.end()), b.end());
    auto& n = t.vertex_adj[v];
    std::sort(n.begin(), n.end());
    n.erase(std::unique(n.begin(), n.end()), n.end());
    for (uint32_t x : b)
      for (uint32_t y : b)
        if (x != y) t.bone_neighbours[x].push_back(y);
  }
  for (auto& n : t.bone_neighbours) {
    std::sort(n.begin(), n.end());
    n.erase(std::unique(n.begin(), n.end()), n.end());
  }
  return t;
}

// Solves one vertex over `cands`, none of which is banned. Writes up to 4 (bone, weight) slots.
void solve_vertex(const MeshAnimation& a, size_t i, const std::vector<uint32_t>& cands, const std::vector<double>& R,
                  const std::vector<RigidTransform>& tr, size_t J, int max_inf, uint16_t* out_b, double* out_w) {
  const size_t F = a.frame_count(), n = cands.size();
  // Columns y_jk = R_jk v_i + t_jk (n x 3F) and the target b (3F).
  std::vector<double> Y(n * 3 * F), b(3 * F);
  const float* v = &a.rest[3 * i];
  for (size_t k = 0; k < F; ++k) {
    const float* f = &a.frame(k)[3 * i];
    for (int c = 0; c < 3; ++c) b[3 * k + size_t(c)] = f[c];
    for (size_t c = 0; c < n; ++c) detail::apply(&R[9 * (k * J + cands[c])], tr[k * J + cands[c]], v, &Y[(c * F + k) * 3]);
  }
  std::vector<double> G(n * n), h(n);
  for (size_t x = 0; x < n; ++x) {
    for (size_t y = x; y < n; ++y) {
      double s = 0;
      for (size_t r = 0; r < 3 * F; ++r) s += Y[x * 3 * F + r] * Y[y * 3 * F + r];
      G[x * n + y] = G[y * n + x] = s;
    }
    double s = 0;
    for (size_t r = 0; r < 3 * F; ++r) s += Y[x * 3 * F + r] * b[r];
    h[x] = s;
  }
  std::vector<char> allowed(n, 1);
  std::vector<double> w = solve_simplex_least_squares(G, h, n, allowed);
  std::vector<size_t> support;
  for (size_t c = 0; c < n; ++c)
    if (w[c] > 0) support.push_back(c);
  if (support.size() > size_t(max_inf)) {
    // Best support of at most max_inf: start from the largest weights, then swap greedily while
    // the re-solved error drops.
    std::sort(support.begin(), support.end(), [&](size_t x, size_t y) { return w[x] > w[y] || (w[x] == w[y] && x < y); });
    std::vector<size_t> pool(support.begin() + max_inf, support.end());
    support.resize(size_t(max_inf));
    auto solve_on = [&](const std::vector<size_t>& s, std::vector<double>& ws) {
      std::vector<char> al(n, 0);
      for (size_t c : s) al[c] = 1;
      ws = solve_simplex_least_squares(G, h, n, al);
      return objective(G, h, n, ws);
    };
    std::vector<double> best_w;
    double best_e = solve_on(support, best_w);
    for (int round = 0; round < 8; ++round) {
      bool improved = false;
      for (size_t s = 0; s < support.size(); ++s)
        for (size_t p = 0; p < pool.size(); ++p) {
          std::vector<size_t> trial = support;
          trial[s] = pool[p];
          std::vector<double> tw;
          double e = solve_on(trial, tw);
          if (e < best_e - 1e-12 * std::fabs(best_e)) {
            std::swap(support[s], pool[p]);
            best_e = e, best_w = tw, improved = true;
          }
        }
      if (!improved) break;
    }
    w = best_w;
  }
  // Largest first, into the 4 slots.
  std::vector<size_t> order(n);
  std::iota(order.begin(), order.end(), size_t(0));
  std::sort(order.begin(), order.end(), [&](size_t x, size_t y) { return w[x] > w[y] || (w[x] == w[y] && cands[x] < cands[y]); });
  for (int s = 0; s < 4; ++s) {
    bool used = s < max_inf && size_t(s) < n && w[order[size_t(s)]] > 0;
    out_b[s] = used ? uint16_t(cands[order[size_t(s)]]) : 0;
    out_w[s] = used ? w[order[size_t(s)]] : 0.0;
  }
}

}  // namespace

SkinWeights solve_skin_weights(const MeshAnimation& a, const std::vector<uint32_t>& labels, size_t J,
                               const std::vector<RigidTransform>& tr, const SkinningOptions& o) {
  const size_t V = a.vertex_count(), F = a.frame_count();
  const int max_inf = std::clamp(o.max_influences, 1, 4);
  Topology topo = build_topology(a, labels, J);
  std::vector<double> R(9 * F * J);
  for (size_t n = 0; n < F * J; ++n) detail::rotation_matrix(tr[n], &R[9 * n]);

  // Single-bone fit error of every bone for every vertex would be V x J x F work; it is cheap
  // for the bone counts rigs use, and finds bones that the cluster adjacency misses.
  std::vector<std::vector<uint32_t>> banned(V);
  auto candidates = [&](size_t i) {
    std::vector<uint32_t> c = topo.vertex_bones[i];
    for (uint32_t b : topo.vertex_bones[i]) c.insert(c.end(), topo.bone_neighbours[b].begin(), topo.bone_neighbours[b].end());
    if (o.extra_best_fit > 0 && J > 1) {
      std::vector<std::pair<double, uint32_t>> fit(J);
      const float* v = &a.rest[3 * i];
      for (size_t j = 0; j < J; ++j) {
        double e = 0;
        for (size_t k = 0; k < F; ++k) {
          double y[3];
          detail::apply(&R[9 * (k * J + j)], tr[k * J + j], v, y);
          const float* f = &a.frame(k)[3 * i];
          for (int d = 0; d < 3; ++d) e += (y[d] - f[d]) * (y[d] - f[d]);
        }
        fit[j] = {e, uint32_t(j)};
      }
      size_t extra = std::min<size_t>(size_t(o.extra_best_fit), J);
      std::partial_sort(fit.begin(), fit.begin() + long(extra), fit.end());
      for (size_t e = 0; e < extra; ++e) c.push_back(fit[e].second);
    }
    std::sort(c.begin(), c.end());
    c.erase(std::unique(c.begin(), c.end()), c.end());
    const auto& ban = banned[i];
    c.erase(std::remove_if(c.begin(), c.end(), [&](uint32_t b) { return std::binary_search(ban.begin(), ban.end(), b); }), c.end());
    if (c.empty() && !topo.vertex_bones[i].empty()) c.push_back(topo.vertex_bones[i][0]);  // its own bone is never banned
    if (c.empty()) c.push_back(0);  // an unreferenced vertex: any bone reproduces it equally badly
    return c;
  };

  SkinWeights s;
  s.bones.assign(V * 4, 0);
  s.weights.assign(V * 4, 0.0);
  auto solve_range = [&](const std::vector<uint32_t>& which) {
    detail::parallel_for(which.size(), o.threads, [&](size_t b, size_t e) {
      for (size_t n = b; n < e; ++n) {
        size_t i = which[n];
        solve_vertex(a, i, candidates(i), R, tr, J, max_inf, &s.bones[4 * i], &s.weights[4 * i]);
      }
    }, 16);
  };
  std::vector<uint32_t> all(V);
  std::iota(all.begin(), all.end(), 0u);
  solve_range(all);
  if (!o.enforce_locality) return s;

  // Locality: a weight on bone j is valid only if the vertex is joined to bone j's triangles by a
  // path of vertices that all carry bone j. Flood-fill per bone from its triangles' vertices.
  auto weight_of = [&](size_t i, uint32_t j) {
    for (int k = 0; k < 4; ++k)
      if (s.weights[4 * i + size_t(k)] > 0 && s.bones[4 * i + size_t(k)] == j) return true;
    return false;
  };
  std::vector<std::vector<uint32_t>> seeds(J);
  for (size_t f = 0; f < a.triangle_count(); ++f)
    for (int m = 0; m < 3; ++m) seeds[labels[f]].push_back(a.triangles[3 * f + size_t(m)]);
  for (int round = 0; round < 8; ++round) {
    std::vector<char> invalid(V * 4, 0);
    std::vector<char> reached(V);
    for (uint32_t j = 0; j < J; ++j) {
      std::fill(reached.begin(), reached.end(), 0);
      std::vector<uint32_t> stack;
      for (uint32_t v : seeds[j])
        if (!reached[v] && weight_of(v, j)) reached[v] = 1, stack.push_back(v);
      while (!stack.empty()) {
        uint32_t v = stack.back();
        stack.pop_back();
        for (uint32_t u : topo.vertex_adj[v])
          if (!reached[u] && weight_of(u, j)) reached[u] = 1, stack.push_back(u);
      }
      for (size_t i = 0; i < V; ++i)
        for (int k = 0; k < 4; ++k)
          if (s.weights[4 * i + size_t(k)] > 0 && s.bones[4 * i + size_t(k)] == j && !reached[i]) invalid[4 * i + size_t(k)] = 1;
    }
    std::vector<uint32_t> redo;
    for (size_t i = 0; i < V; ++i) {
      bool any = false;
      for (int k = 0; k < 4; ++k)
        if (invalid[4 * i + size_t(k)]) {
          auto& ban = banned[i];
          ban.insert(std::upper_bound(ban.begin(), ban.end(), uint32_t(s.bones[4 * i + size_t(k)])), s.bones[4 * i + size_t(k)]);
          ++s.locality_dropped;
          any = true;
        }
      if (any) redo.push_back(uint32_t(i));
    }
    if (redo.empty()) break;
    s.locality_rounds = round + 1;
    solve_range(redo);
  }
  return s;
}

}  // namespace ossify::encoder
