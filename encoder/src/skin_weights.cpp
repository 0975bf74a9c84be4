#include "ossify/encoder/skin_weights.h"

#include "ossify/encoder/piece_bridges.h"

#include <Eigen/Dense>
#include <immintrin.h>
#include <algorithm>
#include <cmath>
#include <numeric>
#include <span>

#include "parallel.h"
#include "row_product.h"
#include "cpu_features.h"
#include "frame_lanes.h"
#include "small_ldlt.h"
#include "support_gram.h"
#include "transform_math.h"

namespace ossify::encoder {

namespace {

double objective(const double* G, const double* h, size_t n, const double* w) {
  double e = 0;
  for (size_t a = 0; a < n; ++a) {
    if (w[a] == 0) continue;
    double s = 0;
    for (size_t b = 0; b < n; ++b) s += G[a * n + b] * w[b];
    e += w[a] * (s - 2 * h[a]);
  }
  return e;
}

// The active set's systems have at most a few dozen unknowns: keep them, and the factorisation's
// workspace, on the stack (heap traffic cost more than the solves).
constexpr size_t kMaxFree = 32;
using SmallMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxFree, kMaxFree>;
using SmallVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxFree, 1>;

// Minimises wᵀGw − 2hᵀw on the simplex over the allowed indices, into w (n). Active set: start at
// the best single index; on the free set P solve the equality-constrained problem exactly (in
// the constraint's null space); step back to feasibility or free the index that most violates
// the KKT conditions.
// `scale` sets the ridge and the tolerance: the mean diagonal of the caller's full G, so that a
// problem gathered down to a few of its indices solves exactly as the masked full one would.
void simplex_solve_scaled(const double* G, const double* h, size_t n, const char* allowed, double scale, double* w) {
  std::fill(w, w + n, 0.0);
  size_t start = n;
  double best = 0;
  for (size_t j = 0; j < n; ++j) {
    if (!allowed[j]) continue;
    double e = G[j * n + j] - 2 * h[j];
    if (start == n || e < best) best = e, start = j;
  }
  if (start == n) return;
  w[start] = 1;
  size_t P[kMaxFree];
  size_t p = 1;
  P[0] = start;
  const double ridge = 1e-13 * scale;  // two bones with identical motion make G_PP singular
  const double tol = 1e-12 * scale;
  double z[kMaxFree];
  for (int iter = 0; iter < 100; ++iter) {
    if (p == 1) {
      z[0] = 1;
    } else if (p <= 4) {
      // Eliminate the constraint with the last free index r: w = e_r + Z y, Z = [I; −1ᵀ]. The
      // reduced Hessian ZᵀGZ stays well scaled when bones move alike (a KKT or Schur-complement
      // solve would cancel two huge terms there), and the ridge picks one of the equal fits.
      const size_t r = P[p - 1];
      double k[3][3], rhs[3], y[3];
      for (size_t x = 0; x + 1 < p; ++x) {
        const size_t ax = P[x];
        for (size_t c = 0; c <= x; ++c) k[x][c] = G[ax * n + P[c]] - G[ax * n + r] - G[r * n + P[c]] + G[r * n + r];
        k[x][x] += 2 * ridge;
        rhs[x] = (h[ax] - G[ax * n + r]) - (h[r] - G[r * n + r]);
      }
      detail::ldlt_solve_upto3(k, rhs, p - 1, y);
      double rest = 1;
      for (size_t x = 0; x + 1 < p; ++x) z[x] = y[x], rest -= z[x];
      z[p - 1] = rest;
    } else {
      // The same on more free indices, with Eigen's LDLT.
      const size_t r = P[p - 1];
      const Eigen::Index m = Eigen::Index(p - 1);
      SmallMatrix K(m, m);
      SmallVector rhs(m);
      for (size_t x = 0; x + 1 < p; ++x) {
        const size_t ax = P[x];
        for (size_t y = 0; y + 1 < p; ++y) {
          const size_t ay = P[y];
          K(Eigen::Index(x), Eigen::Index(y)) = G[ax * n + ay] - G[ax * n + r] - G[r * n + ay] + G[r * n + r];
        }
        K(Eigen::Index(x), Eigen::Index(x)) += 2 * ridge;
        rhs(Eigen::Index(x)) = (h[ax] - G[ax * n + r]) - (h[r] - G[r * n + r]);
      }
      const SmallVector y = K.ldlt().solve(rhs);
      double rest = 1;
      for (size_t x = 0; x + 1 < p; ++x) z[x] = y(Eigen::Index(x)), rest -= z[x];
      z[p - 1] = rest;
    }
    bool feasible = true;
    for (size_t a = 0; a < p; ++a) feasible &= z[a] > 0;
    if (feasible) {
      for (size_t a = 0; a < p; ++a) w[P[a]] = z[a];
      // KKT: with g = G w − h, every free index has g = ν; free the most violating bound index.
      double nu = 0;
      for (size_t a = 0; a < p; ++a) {
        double s = 0;
        for (size_t b = 0; b < p; ++b) s += G[P[a] * n + P[b]] * w[P[b]];
        nu += s - h[P[a]];
      }
      nu /= double(p);
      size_t add = n;
      double most = -tol;
      for (size_t j = 0; j < n; ++j) {
        if (!allowed[j] || w[j] > 0) continue;
        double g = -h[j];
        for (size_t b = 0; b < p; ++b) g += G[j * n + P[b]] * w[P[b]];
        if (g - nu < most) most = g - nu, add = j;
      }
      if (add == n || p == kMaxFree) break;  // optimal (or far more free bones than a skin keeps)
      P[p++] = add;
      continue;
    }
    // Step from w toward z until the first free weight reaches zero, and fix it there.
    double alpha = 1;
    for (size_t a = 0; a < p; ++a) {
      double za = z[a], wa = w[P[a]];
      if (za <= 0) alpha = std::min(alpha, wa / (wa - za));
    }
    size_t kept = 0;
    for (size_t a = 0; a < p; ++a) {
      double& wa = w[P[a]];
      wa += alpha * (z[a] - wa);
      if (wa > 1e-14) P[kept++] = P[a];
      else wa = 0;
    }
    if (kept == 0) {  // cannot happen with Σ w = 1, but never return an empty support
      std::fill(w, w + n, 0.0);
      w[start] = 1;
      P[0] = start, kept = 1;
    }
    p = kept;
  }
  double s = 0;
  for (size_t j = 0; j < n; ++j) s += std::max(0.0, w[j]);
  for (size_t j = 0; j < n; ++j) w[j] = s > 0 ? std::max(0.0, w[j]) / s : 0.0;
}

double mean_diagonal(const double* G, size_t n) {
  double trace = 0;
  for (size_t j = 0; j < n; ++j) trace += G[j * n + j];
  return trace / double(n) + 1e-300;
}

void simplex_solve(const double* G, const double* h, size_t n, const char* allowed, double* w) {
  simplex_solve_scaled(G, h, n, allowed, mean_diagonal(G, n), w);
}

}  // namespace

namespace detail {

namespace {

// Frames [k0, F) of support_gram, one at a time.
void support_gram_scalar(const MeshAnimation& a, const FrameTransforms& fr, const std::vector<RigidTransform>& tr, size_t i,
                         const uint16_t* bones, int n, size_t k0, double G[16], double h[4]) {
  const size_t J = fr.J;
  const float* v = &a.rest[3 * i];
  double y[4][3];
  for (size_t k = k0; k < fr.F; ++k) {
    const float* f = &a.frame(k)[3 * i];
    for (int s = 0; s < n; ++s) apply(&fr.R[9 * (k * J + bones[s])], tr[k * J + bones[s]], v, y[s]);
    for (int x = 0; x < n; ++x) {
      for (int z = x; z < n; ++z) G[4 * x + z] += y[x][0] * y[z][0] + y[x][1] * y[z][1] + y[x][2] * y[z][2];
      h[x] += y[x][0] * f[0] + y[x][1] * f[1] + y[x][2] * f[2];
    }
  }
}

// sum += each lane of terms, lane 0 first.
__attribute__((target("avx2"), always_inline)) inline void add_lanes(double& sum, __m256d terms) {
  alignas(32) double t[4];
  _mm256_store_pd(t, terms);
  sum += t[0], sum += t[1], sum += t[2], sum += t[3];
}

// Four frames per register: the per-frame terms in lanes, then added to each sum lane by lane,
// in frame order. Returns the first frame it left to the scalar loop.
__attribute__((target("avx2"))) size_t support_gram_avx2(const MeshAnimation& a, const FrameTransforms& fr, size_t i,
                                                         const uint16_t* bones, int n, double G[16], double h[4]) {
  const size_t F = fr.F;
  const __m256d v0 = _mm256_set1_pd(double(a.rest[3 * i])), v1 = _mm256_set1_pd(double(a.rest[3 * i + 1])),
                v2 = _mm256_set1_pd(double(a.rest[3 * i + 2]));
  size_t k = 0;
  for (; k + 4 <= F; k += 4) {
    __m256d f[3];
    four_frame_position(&a.frame(k)[3 * i], a.rest.size(), i + 1 < a.vertex_count(), f);
    __m256d y[4][3];
    for (int s = 0; s < n; ++s) four_frame_apply(&fr.M[12 * size_t(bones[s]) * F + k], F, v0, v1, v2, y[s]);
    for (int x = 0; x < n; ++x) {
      for (int z = x; z < n; ++z) {
        __m256d d = _mm256_add_pd(_mm256_mul_pd(y[x][0], y[z][0]), _mm256_mul_pd(y[x][1], y[z][1]));
        add_lanes(G[4 * x + z], _mm256_add_pd(d, _mm256_mul_pd(y[x][2], y[z][2])));
      }
      __m256d d = _mm256_add_pd(_mm256_mul_pd(y[x][0], f[0]), _mm256_mul_pd(y[x][1], f[1]));
      add_lanes(h[x], _mm256_add_pd(d, _mm256_mul_pd(y[x][2], f[2])));
    }
  }
  return k;
}

}  // namespace

void support_gram(const MeshAnimation& a, const FrameTransforms& fr, const std::vector<RigidTransform>& tr, size_t i,
                  const uint16_t* bones, int n, double G[16], double h[4]) {
  std::fill(G, G + 16, 0.0);
  std::fill(h, h + 4, 0.0);
  const size_t k0 = fr.M.empty() ? 0 : support_gram_avx2(a, fr, i, bones, n, G, h);
  support_gram_scalar(a, fr, tr, i, bones, n, k0, G, h);
}

}  // namespace detail

namespace {
// Vertex i's slots largest weight first (ties by bone index), as every reader of a skin expects.
void sort_slots_largest_first(SkinWeights& skin, size_t i) {
  uint16_t* bones = &skin.bones[4 * i];
  double* w = &skin.weights[4 * i];
  for (int x = 1; x < 4; ++x)
    for (int z = x; z > 0 && (w[z] > w[z - 1] || (w[z] == w[z - 1] && w[z] > 0 && bones[z] < bones[z - 1])); --z)
      std::swap(w[z], w[z - 1]), std::swap(bones[z], bones[z - 1]);
}

// Vertex i's best weights on exactly the n <= 4 bones `bones`, starting from `current` (n; 0 for a
// bone it does not carry yet), into `out`. Returns how far the fit's objective falls, or 0 when it
// does not, or when a weight would reach 0: that would drop a bone another vertex's locality path
// may need.
double fit_on_bones(const MeshAnimation& a, const detail::FrameTransforms& frames, const std::vector<RigidTransform>& tr,
                    size_t i, const uint16_t* bones, int n, const double* current, double* out) {
  double G[16], h[4];
  detail::support_gram(a, frames, tr, i, bones, n, G, h);
  double Gn[16] = {}, hn[4] = {};
  for (int x = 0; x < n; ++x) {
    for (int z = 0; z < n; ++z) Gn[x * n + z] = x <= z ? G[4 * x + z] : G[4 * z + x];
    hn[x] = h[x];
  }
  const char allowed[4] = {1, 1, 1, 1};
  simplex_solve(Gn, hn, size_t(n), allowed, out);
  for (int x = 0; x < n; ++x)
    if (!(out[x] > 0)) return 0;
  const double gain = objective(Gn, hn, size_t(n), current) - objective(Gn, hn, size_t(n), out);
  return gain > 0 ? gain : 0;
}
}  // namespace

void refit_weights_on_support(const MeshAnimation& a, size_t J, const std::vector<RigidTransform>& tr, SkinWeights& skin,
                              int threads) {
  const size_t V = a.vertex_count(), F = a.frame_count();
  const detail::FrameTransforms frames = detail::frame_transforms(tr, J, F);
  detail::parallel_for(V, threads, [&](size_t b, size_t e) {
    for (size_t i = b; i < e; ++i) {
      uint16_t* bones = &skin.bones[4 * i];
      double* w = &skin.weights[4 * i];
      int n = 0;
      while (n < 4 && w[n] > 0) ++n;  // slots are filled largest first
      if (n < 2) continue;
      double wn[4];
      if (fit_on_bones(a, frames, tr, i, bones, n, w, wn) > 0) std::copy(wn, wn + n, w);
    }
  });
  for (size_t i = 0; i < V; ++i) sort_slots_largest_first(skin, i);
}

size_t grow_weights_from_neighbours(const MeshAnimation& a, size_t J, const std::vector<RigidTransform>& tr, SkinWeights& skin,
                                    const MeshEdges& edges, int max_influences, int threads) {
  const size_t V = a.vertex_count(), F = a.frame_count();
  const int cap = std::clamp(max_influences, 1, 4);
  if (cap < 2 || edges.begin.size() != V + 1) return 0;
  const detail::FrameTransforms frames = detail::frame_transforms(tr, J, F);
  // Every vertex decides from the skin as it was: a bone that a neighbour carried then keeps its
  // path through that neighbour, since no vertex loses a bone in this step.
  const SkinWeights before = skin;
  // The pairs of bones that share a vertex: a J x J bit table (8 MB at 8,192 bones), else sorted
  // keys x·J + z for the thousands of bones `--bones` allows.
  const bool table = J <= 8192;
  std::vector<uint64_t> bits(table ? (J * J + 63) / 64 : 0), keys;
  for (size_t i = 0; i < V; ++i)
    for (int x = 0; x < 4 && before.weights[4 * i + size_t(x)] > 0; ++x)
      for (int z = 0; z < 4 && before.weights[4 * i + size_t(z)] > 0; ++z) {
        const uint64_t key = uint64_t(before.bones[4 * i + size_t(x)]) * J + before.bones[4 * i + size_t(z)];
        if (table)
          bits[key >> 6] |= uint64_t(1) << (key & 63);
        else
          keys.push_back(key);
      }
  if (!table) {
    std::sort(keys.begin(), keys.end());
    keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  }
  auto share = [&](uint32_t x, uint32_t z) {
    const uint64_t key = uint64_t(x) * J + z;
    return table ? (bits[key >> 6] >> (key & 63)) & 1 : std::binary_search(keys.begin(), keys.end(), key);
  };
  std::vector<uint8_t> grown(V, 0);
  detail::parallel_for(V, threads, [&](size_t b, size_t e) {
    for (size_t i = b; i < e; ++i) {
      const uint16_t* own = &before.bones[4 * i];
      const double* w = &before.weights[4 * i];
      int n = 0;
      while (n < 4 && w[n] > 0) ++n;  // slots are filled largest first
      if (n == 0 || n >= cap) continue;
      auto eligible = [&](uint32_t j) {  // not carried yet, and already sharing a vertex with every bone it has
        for (int x = 0; x < n; ++x)
          if (own[x] == j || !share(j, own[x])) return false;
        return true;
      };
      double best_gain = 0;
      uint16_t best_bones[4];
      double best_w[4];
      uint32_t tried[32];
      int tried_n = 0;
      for (uint32_t k = edges.begin[i]; k < edges.begin[i + 1]; ++k) {
        const uint32_t u = edges.neighbours[k];
        for (int s = 0; s < 4 && before.weights[4 * u + size_t(s)] > 0; ++s) {
          const uint32_t j = before.bones[4 * u + size_t(s)];
          if (!eligible(j) || std::find(tried, tried + tried_n, j) != tried + tried_n) continue;
          if (tried_n < 32) tried[tried_n++] = j;
          uint16_t bones[4];
          std::copy(own, own + n, bones);
          bones[n] = uint16_t(j);
          const int m = n + 1;
          double wo[4] = {0, 0, 0, 0}, wm[4];
          std::copy(w, w + n, wo);
          const double gain = fit_on_bones(a, frames, tr, i, bones, m, wo, wm);
          if (gain > best_gain) {
            best_gain = gain;
            std::copy(bones, bones + m, best_bones);
            std::copy(wm, wm + m, best_w);
          }
        }
      }
      if (best_gain > 0) {
        for (int x = 0; x <= n; ++x) skin.bones[4 * i + size_t(x)] = best_bones[x], skin.weights[4 * i + size_t(x)] = best_w[x];
        grown[i] = 1;
      }
    }
  });
  size_t count = 0;
  for (size_t i = 0; i < V; ++i)
    if (grown[i]) sort_slots_largest_first(skin, i), ++count;
  return count;
}

std::vector<double> solve_simplex_least_squares(const std::vector<double>& G, const std::vector<double>& h, size_t n,
                                                const std::vector<char>& allowed) {
  std::vector<double> w(n, 0.0);
  simplex_solve(G.data(), h.data(), n, allowed.data(), w.data());
  return w;
}

namespace {

// Which bones a vertex may take before any fit: those of its triangles, and their neighbours in the
// cluster adjacency (bones that share a vertex).
struct Topology {
  std::vector<uint32_t> begin, bones;                  // V + 1 and CSR: vertex i's triangles' bones, sorted, unique
  std::vector<std::vector<uint32_t>> bone_neighbours;  // J lists, sorted

  std::span<const uint32_t> vertex_bones(size_t i) const { return {bones.data() + begin[i], bones.data() + begin[i + 1]}; }
};

// `bridges` (MeshEdges::bridges) join separate pieces: the bones at one end of a bridge neighbour
// those at the other, as if the two vertices shared a triangle.
Topology build_topology(const MeshAnimation& a, const std::vector<uint32_t>& labels, size_t J,
                        const std::vector<std::pair<uint32_t, uint32_t>>& bridges) {
  Topology t;
  const size_t V = a.vertex_count(), T = a.triangle_count();
  std::vector<uint32_t> at(V + 1, 0);
  for (size_t n = 0; n < 3 * T; ++n) ++at[a.triangles[n] + 1];
  for (size_t i = 0; i < V; ++i) at[i + 1] += at[i];
  std::vector<uint32_t> all(3 * T);
  std::vector<uint32_t> fill(at.begin(), at.end() - 1);
  for (size_t f = 0; f < T; ++f)
    for (int m = 0; m < 3; ++m) all[fill[a.triangles[3 * f + size_t(m)]]++] = labels[f];
  t.begin.assign(V + 1, 0);
  t.bones.reserve(3 * T);
  std::vector<char> adjacent(J * J, 0);
  for (size_t i = 0; i < V; ++i) {
    auto first = all.begin() + at[i], last = all.begin() + at[i + 1];
    std::sort(first, last);
    last = std::unique(first, last);
    for (auto x = first; x != last; ++x)
      for (auto y = first; y != last; ++y)
        if (*x != *y) adjacent[size_t(*x) * J + *y] = 1;
    t.bones.insert(t.bones.end(), first, last);
    t.begin[i + 1] = uint32_t(t.bones.size());
  }
  for (auto [u, v] : bridges)
    for (uint32_t x : t.vertex_bones(u))
      for (uint32_t y : t.vertex_bones(v))
        if (x != y) adjacent[size_t(x) * J + y] = adjacent[size_t(y) * J + x] = 1;
  t.bone_neighbours.resize(J);
  for (size_t x = 0; x < J; ++x)
    for (size_t y = 0; y < J; ++y)
      if (adjacent[x * J + y]) t.bone_neighbours[x].push_back(uint32_t(y));
  return t;
}

// What the per-vertex normal equations need from the transforms, summed over frames once per
// solve so that a vertex's Gram matrix costs O(1) per bone pair instead of O(F):
//   G_ab(v) = Σ_k (R_ak v + t_ak)·(R_bk v + t_bk) = vᵀ A_ab v + v·(B_ab + B_ba) + c_ab,
//   A_ab = Σ_k R_akᵀ R_bk (3x3), B_ab = Σ_k R_akᵀ t_bk (3), c_ab = Σ_k t_ak·t_bk.
// And h_ij = Σ_k v_ikᵀ (R_jk v_i + t_jk) for every bone at once is one matrix product:
//   H (V x J) = P (V x 12F) Q (12F x J), P_i = [v_ik ⊗ (v_i, 1)]_k, Q_j = [R_jk | t_jk]_k.
struct BoneMoments {
  size_t J = 0;
  std::vector<double> A, B, c;                                  // J x J x 9, J x J x 3, J x J
  size_t Jp = 0;                                                // J padded for row_product
  std::vector<double> Q;                                        // 12F x Jp, row-major
  std::vector<double> self;                                     // 13 x Jp: A_jj (9), B_jj (3), c_jj

  BoneMoments(const MeshAnimation& a, const std::vector<double>& R, const std::vector<RigidTransform>& tr, size_t bones,
              int threads)
      : J(bones), A(J * J * 9, 0.0), B(J * J * 3, 0.0), c(J * J, 0.0),
        Jp((bones + detail::kRowProductPad - 1) / detail::kRowProductPad * detail::kRowProductPad),
        Q(12 * a.frame_count() * Jp, 0.0) {
    const size_t F = a.frame_count();
    detail::parallel_for(J, threads, [&](size_t jb, size_t je) {
      for (size_t x = jb; x < je; ++x)
        for (size_t k = 0; k < F; ++k) {
          const double* Ra = &R[9 * (k * J + x)];
          const auto& ta = tr[k * J + x].translation;
          for (size_t y = 0; y < J; ++y) {
            const double* Rb = &R[9 * (k * J + y)];
            const auto& tb = tr[k * J + y].translation;
            double* Axy = &A[9 * (x * J + y)];
            for (int r = 0; r < 3; ++r)
              for (int q = 0; q < 3; ++q) Axy[3 * r + q] += Ra[r] * Rb[q] + Ra[3 + r] * Rb[3 + q] + Ra[6 + r] * Rb[6 + q];
            double* Bxy = &B[3 * (x * J + y)];
            for (int r = 0; r < 3; ++r) Bxy[r] += Ra[r] * tb[0] + Ra[3 + r] * tb[1] + Ra[6 + r] * tb[2];
            c[x * J + y] += ta[0] * tb[0] + ta[1] * tb[1] + ta[2] * tb[2];
          }
        }
    }, 1);
    for (size_t k = 0; k < F; ++k)
      for (size_t j = 0; j < J; ++j)
        for (int r = 0; r < 3; ++r) {
          for (int q = 0; q < 3; ++q) Q[(12 * k + 4 * size_t(r) + size_t(q)) * Jp + j] = R[9 * (k * J + j) + 3 * size_t(r) + size_t(q)];
          Q[(12 * k + 4 * size_t(r) + 3) * Jp + j] = tr[k * J + j].translation[size_t(r)];
        }
    // Each bone's own terms, bone-minor (13 rows of Jp), for single_fits.
    self.assign(13 * Jp, 0.0);
    for (size_t j = 0; j < J; ++j) {
      for (size_t n = 0; n < 9; ++n) self[n * Jp + j] = A[9 * (j * J + j) + n];
      for (size_t r = 0; r < 3; ++r) self[(9 + r) * Jp + j] = B[3 * (j * J + j) + r];
      self[12 * Jp + j] = c[j * J + j];
    }
  }

  double gram(size_t x, size_t y, const double v[3]) const {
    const double* M = &A[9 * (x * J + y)];
    const double* bxy = &B[3 * (x * J + y)];
    const double* byx = &B[3 * (y * J + x)];
    double e = c[x * J + y];
    for (int r = 0; r < 3; ++r)
      e += v[r] * (M[3 * r] * v[0] + M[3 * r + 1] * v[1] + M[3 * r + 2] * v[2] + bxy[r] + byx[r]);
    return e;
  }

  // fit[j] = gram(j, j, v) − 2 h[j] for every bone (fit holds Jp values), the same operations in
  // the same order, four bones per register where the CPU has AVX2 (no fused multiply-add there).
  void single_fits(const double v[3], const double* h, double* fit) const;
};

__attribute__((target("avx2"))) void single_fits_avx2(const double* self, size_t Jp, const double v[3], const double* h,
                                                      double* fit) {
  const __m256d x[3] = {_mm256_set1_pd(v[0]), _mm256_set1_pd(v[1]), _mm256_set1_pd(v[2])}, two = _mm256_set1_pd(2.0);
  for (size_t j = 0; j < Jp; j += 4) {
    __m256d e = _mm256_loadu_pd(self + 12 * Jp + j);
    for (size_t r = 0; r < 3; ++r) {
      __m256d t = _mm256_mul_pd(_mm256_loadu_pd(self + (3 * r) * Jp + j), x[0]);
      t = _mm256_add_pd(t, _mm256_mul_pd(_mm256_loadu_pd(self + (3 * r + 1) * Jp + j), x[1]));
      t = _mm256_add_pd(t, _mm256_mul_pd(_mm256_loadu_pd(self + (3 * r + 2) * Jp + j), x[2]));
      const __m256d b = _mm256_loadu_pd(self + (9 + r) * Jp + j);
      t = _mm256_add_pd(_mm256_add_pd(t, b), b);
      e = _mm256_add_pd(e, _mm256_mul_pd(x[r], t));
    }
    _mm256_storeu_pd(fit + j, _mm256_sub_pd(e, _mm256_mul_pd(two, _mm256_loadu_pd(h + j))));
  }
}

void BoneMoments::single_fits(const double v[3], const double* h, double* fit) const {
  if (detail::cpu_has_avx2() && Jp % 4 == 0) return single_fits_avx2(self.data(), Jp, v, h, fit);
  for (size_t j = 0; j < J; ++j) fit[j] = gram(j, j, v) - 2 * h[j];
}

// Σ_k ‖Σ_s w_s (R_jk v_i + t_jk) − v_ik‖² − Σ_k ‖v_ik‖² of one vertex's 4 slots: the error up to a
// constant of the vertex, enough to compare two weight sets.
double vertex_objective(const BoneMoments& mo, const double v[3], const double* hrow, const uint16_t* b, const double* w) {
  double e = 0;
  for (int x = 0; x < 4; ++x) {
    if (w[x] == 0) continue;
    double g = 0;
    for (int y = 0; y < 4; ++y)
      if (w[y] != 0) g += w[y] * mo.gram(b[x], b[y], v);
    e += w[x] * (g - 2 * hrow[b[x]]);
  }
  return e;
}

// Per-thread buffers of the vertex solves, so the loop allocates only when a vertex has more
// candidates than any before it.
struct VertexScratch {
  std::vector<double> G, h, w, trial_w, best_w, P, single;
  std::vector<char> allowed;
  std::vector<size_t> support, pool, order;
  std::vector<std::pair<double, uint32_t>> fit;
  std::vector<uint32_t> cands;
};

// Solves one vertex over `cands` (none banned), with hrow = h_ij for every bone j. Writes up to 4
// (bone, weight) slots.
void solve_vertex(const MeshAnimation& a, size_t i, const std::vector<uint32_t>& cands, const BoneMoments& mo,
                  const double* hrow, int max_inf, VertexScratch& sc, uint16_t* out_b, double* out_w) {
  const size_t n = cands.size();
  double v[3] = {a.rest[3 * i], a.rest[3 * i + 1], a.rest[3 * i + 2]};
  sc.G.resize(n * n);
  sc.h.resize(n);
  for (size_t x = 0; x < n; ++x) {
    for (size_t y = x; y < n; ++y) sc.G[x * n + y] = sc.G[y * n + x] = mo.gram(cands[x], cands[y], v);
    sc.h[x] = hrow[cands[x]];
  }
  const double* G = sc.G.data();
  const double* h = sc.h.data();
  sc.allowed.assign(n, 1);
  sc.w.resize(n);
  simplex_solve(G, h, n, sc.allowed.data(), sc.w.data());
  std::vector<double>& w = sc.w;
  auto& support = sc.support;
  support.clear();
  for (size_t c = 0; c < n; ++c)
    if (w[c] > 0) support.push_back(c);
  if (support.size() > size_t(max_inf)) {
    // Best support of at most max_inf: start from the largest weights, then swap greedily while
    // the re-solved error drops.
    std::sort(support.begin(), support.end(), [&](size_t x, size_t y) { return w[x] > w[y] || (w[x] == w[y] && x < y); });
    sc.pool.assign(support.begin() + max_inf, support.end());
    auto& pool = sc.pool;
    support.resize(size_t(max_inf));
    sc.trial_w.resize(n);
    // Each trial solves on at most 4 indices: gather them (in index order, with the full
    // problem's scale) so that the solve and its objective cost O(16), not O(n) per step. The
    // result is the masked full solve's, bit for bit.
    const double scale = mean_diagonal(G, n);
    auto solve_on = [&](std::vector<double>& ws) {
      size_t idx[4], m = 0;
      for (size_t c = 0; c < n; ++c)
        if (sc.allowed[c]) idx[m++] = c;
      double Gs[16], hs[4], wsub[4];
      const char all[4] = {1, 1, 1, 1};
      for (size_t x = 0; x < m; ++x) {
        hs[x] = h[idx[x]];
        for (size_t y = 0; y < m; ++y) Gs[x * m + y] = G[idx[x] * n + idx[y]];
      }
      simplex_solve_scaled(Gs, hs, m, all, scale, wsub);
      std::fill(ws.begin(), ws.end(), 0.0);
      for (size_t x = 0; x < m; ++x) ws[idx[x]] = wsub[x];
      return objective(Gs, hs, m, wsub);
    };
    std::fill(sc.allowed.begin(), sc.allowed.end(), 0);
    for (size_t c : support) sc.allowed[c] = 1;
    sc.best_w.resize(n);
    double best_e = solve_on(sc.best_w);
    for (int round = 0; round < 8; ++round) {
      bool improved = false;
      for (size_t s = 0; s < support.size(); ++s)
        for (size_t p = 0; p < pool.size(); ++p) {
          sc.allowed[support[s]] = 0, sc.allowed[pool[p]] = 1;
          double e = solve_on(sc.trial_w);
          if (e < best_e - 1e-12 * std::fabs(best_e)) {
            std::swap(support[s], pool[p]);
            best_e = e, improved = true;
            std::swap(sc.best_w, sc.trial_w);
          } else {
            sc.allowed[pool[p]] = 0, sc.allowed[support[s]] = 1;
          }
        }
      if (!improved) break;
    }
    std::swap(w, sc.best_w);
  }
  // Largest first, into the 4 slots.
  auto& order = sc.order;
  order.resize(n);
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
                               const std::vector<RigidTransform>& tr, const SkinningOptions& o, const SkinWeights* previous,
                               const MeshEdges* edges) {
  const size_t V = a.vertex_count(), F = a.frame_count();
  const int max_inf = std::clamp(o.max_influences, 1, 4);
  // The locality rule walks the mesh's edges and bridges; without it, the bridges still widen the
  // candidates, and only they are needed.
  MeshEdges own_edges;
  if (!edges && o.enforce_locality) own_edges = mesh_edges(a, o.threads);
  else if (!edges) own_edges.bridges = piece_bridges(a).pairs;
  const MeshEdges& mesh = edges ? *edges : own_edges;
  Topology topo = build_topology(a, labels, J, mesh.bridges);
  std::vector<double> R(9 * F * J);
  for (size_t n = 0; n < F * J; ++n) detail::rotation_matrix(tr[n], &R[9 * n]);
  const BoneMoments mo(a, R, tr, J, o.threads);

  // The single-bone fit of every bone for every vertex, ‖v_ik‖² aside: G_jj(v) − 2 h_ij. It finds
  // bones that the cluster adjacency misses.
  std::vector<std::vector<uint32_t>> banned(V);
  auto candidates = [&](size_t i, const double* hrow, VertexScratch& sc) {
    std::vector<uint32_t>& c = sc.cands;
    const auto own = topo.vertex_bones(i);
    c.assign(own.begin(), own.end());
    for (uint32_t b : own) c.insert(c.end(), topo.bone_neighbours[b].begin(), topo.bone_neighbours[b].end());
    if (o.extra_best_fit > 0 && J > 1) {
      sc.fit.resize(J);
      sc.single.resize(mo.Jp);
      const double v[3] = {a.rest[3 * i], a.rest[3 * i + 1], a.rest[3 * i + 2]};
      mo.single_fits(v, hrow, sc.single.data());
      for (size_t j = 0; j < J; ++j) sc.fit[j] = {sc.single[j], uint32_t(j)};
      size_t extra = std::min<size_t>(size_t(o.extra_best_fit), J);
      std::partial_sort(sc.fit.begin(), sc.fit.begin() + long(extra), sc.fit.end());
      for (size_t e = 0; e < extra; ++e) c.push_back(sc.fit[e].second);
    }
    std::sort(c.begin(), c.end());
    c.erase(std::unique(c.begin(), c.end()), c.end());
    const auto& ban = banned[i];
    c.erase(std::remove_if(c.begin(), c.end(), [&](uint32_t b) { return std::binary_search(ban.begin(), ban.end(), b); }), c.end());
    if (c.empty() && !own.empty()) c.push_back(own[0]);  // its own bone is never banned
    if (c.empty()) c.push_back(0);  // an unreferenced vertex: any bone reproduces it equally badly
    return c;
  };

  SkinWeights s;
  s.bones.assign(V * 4, 0);
  s.weights.assign(V * 4, 0.0);
  constexpr size_t kBlock = 32;  // vertices per H block: P is kBlock x 12F
  // H (V x Jp) is kept for the locality rounds' re-solves: it depends on the transforms only.
  std::vector<double> h_all(V * mo.Jp);
  auto solve_one = [&](size_t i, VertexScratch& sc) {
    const double* hrow = &h_all[i * mo.Jp];
    solve_vertex(a, i, candidates(i, hrow, sc), mo, hrow, max_inf, sc, &s.bones[4 * i], &s.weights[4 * i]);
    if (!previous) return;
    // The support search is a heuristic: never return worse weights than the caller's, unless
    // locality has banned one of their bones.
    const uint16_t* pb = &previous->bones[4 * i];
    const double* pw = &previous->weights[4 * i];
    bool usable = true;
    for (int k = 0; k < 4; ++k)
      if (pw[k] > 0) usable &= !std::binary_search(banned[i].begin(), banned[i].end(), uint32_t(pb[k]));
    const double v[3] = {a.rest[3 * i], a.rest[3 * i + 1], a.rest[3 * i + 2]};
    if (usable && vertex_objective(mo, v, hrow, pb, pw) < vertex_objective(mo, v, hrow, &s.bones[4 * i], &s.weights[4 * i])) {
      std::copy(pb, pb + 4, &s.bones[4 * i]);
      std::copy(pw, pw + 4, &s.weights[4 * i]);
    }
  };
  detail::parallel_for_dynamic<VertexScratch>((V + kBlock - 1) / kBlock, o.threads, [&](size_t blk, VertexScratch& sc) {
    const size_t b = blk * kBlock, e = std::min(V, b + kBlock);
    sc.P.resize((e - b) * 12 * F);
    for (size_t i = b; i < e; ++i) {
      const float* v = &a.rest[3 * i];
      double* row = &sc.P[(i - b) * 12 * F];
      for (size_t k = 0; k < F; ++k) {
        const float* f = &a.frame(k)[3 * i];
        for (int r = 0; r < 3; ++r) {
          double* out = row + 12 * k + 4 * size_t(r);
          out[0] = double(f[r]) * v[0], out[1] = double(f[r]) * v[1], out[2] = double(f[r]) * v[2], out[3] = f[r];
        }
      }
    }
    detail::row_product(sc.P.data(), e - b, 12 * F, mo.Q.data(), mo.Jp, &h_all[b * mo.Jp]);
    for (size_t i = b; i < e; ++i) solve_one(i, sc);
  });
  auto solve_range = [&](const std::vector<uint32_t>& which) {
    const size_t blocks = (which.size() + kBlock - 1) / kBlock;
    detail::parallel_for_dynamic<VertexScratch>(blocks, o.threads, [&](size_t blk, VertexScratch& sc) {
      for (size_t n = blk * kBlock; n < std::min(which.size(), (blk + 1) * kBlock); ++n) solve_one(which[n], sc);
    });
  };
  if (!o.enforce_locality) return s;

  // Locality: a weight on bone j is valid only if the vertex is joined to bone j's triangles by a
  // path of vertices that all carry bone j.
  const std::vector<uint32_t>& nbr_begin = mesh.begin;
  const std::vector<uint32_t>& nbr = mesh.neighbours;
  // Per vertex, bit sets over the bones (W words each): the bones it carries, and of those the
  // ones that reach a triangle of their bone through carriers. `valid` starts at the carried
  // bones of the vertex's own triangles and spreads along edges to neighbours that carry the same
  // bones; every bone floods at once, a word of bones per operation, and a vertex is revisited
  // only when its set grows (at most 4 times), so a round costs a few passes over the edges.
  // The result is the unique least fixed point, whatever the visiting order.
  const size_t W = (J + 63) / 64;
  constexpr int kMaxLocalityRounds = 32;
  std::vector<uint64_t> own_set(V * W, 0), carried(V * W, 0), valid(V * W), lost(W, 0);
  for (size_t i = 0; i < V; ++i)
    for (uint32_t j : topo.vertex_bones(i)) own_set[i * W + j / 64] |= uint64_t(1) << (j % 64);
  for (size_t x = 0; x < 4 * V; ++x)
    if (s.weights[x] > 0) carried[(x / 4) * W + s.bones[x] / 64] |= uint64_t(1) << (s.bones[x] % 64);
  std::vector<uint64_t> now(W);
  std::vector<uint32_t> queue, redo;
  std::vector<uint8_t> dropped_at(V);  // the weights each vertex had banned this round
  std::vector<char> queued(V, 0);
  auto push = [&](uint32_t i) {
    if (!queued[i]) queued[i] = 1, queue.push_back(i);
  };
  for (int round = 0;; ++round) {
    queue.clear();
    if (round == 0) {
      for (size_t i = 0; i < V; ++i) {
        bool any = false;
        for (size_t q = 0; q < W; ++q) any |= (valid[i * W + q] = carried[i * W + q] & own_set[i * W + q]) != 0;
        if (any) push(uint32_t(i));
      }
    } else {
      // After a round only the re-solved vertices carry other bones, so the last fixed point is
      // repaired instead of rebuilt, to the same result. A bone that some vertex stopped carrying
      // where it was valid (`lost`) may have lost a bridge: it floods again from its seeds. Any
      // other valid bit stays valid (its path of carriers is intact), and new bits can only
      // spread from the re-solved vertices or into them from their neighbours.
      bool any_lost = false;
      for (size_t q = 0; q < W; ++q) any_lost |= lost[q] != 0;
      if (any_lost)
        for (size_t i = 0; i < V; ++i) {
          bool seeded = false;
          for (size_t q = 0; q < W; ++q) {
            const uint64_t seeds = carried[i * W + q] & own_set[i * W + q] & lost[q];
            valid[i * W + q] = (valid[i * W + q] & ~lost[q]) | seeds;
            seeded |= seeds != 0;
          }
          if (seeded) push(uint32_t(i));
        }
      for (uint32_t i : redo) {
        for (size_t q = 0; q < W; ++q)
          valid[i * W + q] = (valid[i * W + q] & carried[i * W + q]) | (carried[i * W + q] & own_set[i * W + q]);
        push(i);
        for (uint32_t n = nbr_begin[i]; n < nbr_begin[i + 1]; ++n) push(nbr[n]);
      }
    }
    for (size_t head = 0; head < queue.size(); ++head) {
      const uint32_t u = queue[head];
      queued[u] = 0;
      for (uint32_t n = nbr_begin[u]; n < nbr_begin[u + 1]; ++n) {
        const uint32_t v = nbr[n];
        bool grew = false;
        for (size_t q = 0; q < W; ++q) {
          const uint64_t add = valid[u * W + q] & carried[v * W + q] & ~valid[v * W + q];
          valid[v * W + q] |= add;
          grew |= add != 0;
        }
        if (grew) push(v);
      }
    }
    // Each vertex's invalid weights banned (in parallel: a vertex's bans are its own), then the
    // vertices to re-solve listed in index order.
    detail::parallel_for(V, o.threads, [&](size_t b, size_t e) {
      for (size_t i = b; i < e; ++i) {
        dropped_at[i] = 0;
        // A vertex on no triangle is joined to no bone's triangles: the rule cannot apply to it
        // (and no weight of it would ever pass), so it keeps its fit.
        if (topo.vertex_bones(i).empty()) continue;
        for (uint32_t x = uint32_t(4 * i); x < 4 * i + 4; ++x) {
          const uint32_t j = s.bones[x];
          if (s.weights[x] > 0 && !(valid[i * W + j / 64] >> (j % 64) & 1)) {
            auto& ban = banned[i];
            ban.insert(std::upper_bound(ban.begin(), ban.end(), j), j);
            ++dropped_at[i];
          }
        }
      }
    }, 2048);
    redo.clear();
    for (size_t i = 0; i < V; ++i)
      if (dropped_at[i]) redo.push_back(uint32_t(i)), s.locality_dropped += dropped_at[i];
    if (redo.empty()) break;
    if (round == kMaxLocalityRounds) {
      // Each round bans at least one more (vertex, bone) pair, so the rounds end, but not always
      // soon. Past the cap, the invalid weights are dropped and the rest rescaled: a vertex keeps
      // every valid bone, so no other vertex loses a path, and the result meets the rule.
      for (uint32_t i : redo) {
        uint16_t* b = &s.bones[4 * size_t(i)];
        double* w = &s.weights[4 * size_t(i)];
        int kept = 0;
        double sum = 0;
        for (int x = 0; x < 4; ++x)
          if (w[x] > 0 && (valid[size_t(i) * W + b[x] / 64] >> (b[x] % 64) & 1)) b[kept] = b[x], w[kept] = w[x], sum += w[x], ++kept;
        for (int x = 0; x < kept; ++x) w[x] /= sum;
        if (kept == 0) b[0] = uint16_t(topo.vertex_bones(i)[0]), w[0] = 1, kept = 1;  // its own bone: valid once carried
        for (int x = kept; x < 4; ++x) b[x] = 0, w[x] = 0;
      }
      break;
    }
    s.locality_rounds = round + 1;
    solve_range(redo);
    std::fill(lost.begin(), lost.end(), 0);
    for (uint32_t i : redo) {
      uint64_t* c = &carried[size_t(i) * W];
      const uint64_t* was_valid = &valid[size_t(i) * W];
      std::fill(now.begin(), now.end(), 0);
      for (size_t x = 4 * size_t(i); x < 4 * size_t(i) + 4; ++x)
        if (s.weights[x] > 0) now[s.bones[x] / 64] |= uint64_t(1) << (s.bones[x] % 64);
      for (size_t q = 0; q < W; ++q) lost[q] |= c[q] & ~now[q] & was_valid[q], c[q] = now[q];
    }
  }
  return s;
}

}  // namespace ossify::encoder
