#include "ossify/encoder/face_clustering.h"

#include <algorithm>
#include <cstdlib>
#include <memory>
#include <cmath>
#include <numeric>
#include <queue>
#include <unordered_map>

#if defined(__x86_64__)
#include <immintrin.h>
#endif

#include "ossify/encoder/piece_bridges.h"
#include "cpu_features.h"
#include "parallel.h"
#include "transform_math.h"

namespace ossify::encoder {

namespace {

// Centroid (vertex average) of V x 3 positions, in double.
std::array<double, 3> centroid(std::span<const float> p) {
  std::array<double, 3> c{0, 0, 0};
  const size_t V = p.size() / 3;
  for (size_t i = 0; i < V; ++i)
    for (int d = 0; d < 3; ++d) c[size_t(d)] += p[3 * i + size_t(d)];
  for (double& x : c) x /= double(std::max<size_t>(V, 1));
  return c;
}

// The records (F each) of the clusters of more than one triangle, in slots that the merges take
// and give back. A single triangle's records are recomputed from its corners when needed, never
// stored: T x F records are large (horse-gallop: 110 MB; 85k faces: 555 MB), and on this
// project's VM their first touch cost more than all the clustering's arithmetic (0.15 s of page
// faults for horse-gallop's), while at most 1,484 clusters of several triangles are alive at once
// on horse-gallop (9% of its triangles).
class RecordPool {
 public:
  static constexpr uint32_t kNone = ~uint32_t(0);
  explicit RecordPool(size_t frames) : F_(frames) {}
  uint32_t acquire() {
    if (free_.empty()) {
      chunks_.push_back(std::make_unique_for_overwrite<RigidRecord[]>(kChunkSlots * F_));
      for (uint32_t s = 0; s < kChunkSlots; ++s) free_.push_back(uint32_t((chunks_.size() - 1) * kChunkSlots + (kChunkSlots - 1 - s)));
    }
    const uint32_t slot = free_.back();
    free_.pop_back();
    return slot;
  }
  void release(uint32_t slot) { free_.push_back(slot); }
  RigidRecord* records(uint32_t slot) { return &chunks_[slot / kChunkSlots][size_t(slot % kChunkSlots) * F_]; }

 private:
  static constexpr uint32_t kChunkSlots = 64;
  size_t F_;
  std::vector<std::unique_ptr<RigidRecord[]>> chunks_;
  std::vector<uint32_t> free_;
};

// triangle_record(a, b) with the rest-pose half (area, ∫p⁰, Σ a_m, ∫|p⁰|²) computed once per
// triangle instead of once per frame.
struct RestTriangle {
  double a[3][3], sa[3], area, s, qa;
  explicit RestTriangle(const double r[3][3]) {
    double e1[3], e2[3];
    for (int c = 0; c < 3; ++c) e1[c] = r[1][c] - r[0][c], e2[c] = r[2][c] - r[0][c];
    const double cx = e1[1] * e2[2] - e1[2] * e2[1], cy = e1[2] * e2[0] - e1[0] * e2[2], cz = e1[0] * e2[1] - e1[1] * e2[0];
    area = 0.5 * std::sqrt(cx * cx + cy * cy + cz * cz);
    if (!(area > 0)) area = 0;
    s = area / 12.0;
    qa = 0;
    for (int m = 0; m < 3; ++m)
      for (int c = 0; c < 3; ++c) a[m][c] = r[m][c], qa += r[m][c] * r[m][c];
    for (int c = 0; c < 3; ++c) sa[c] = r[0][c] + r[1][c] + r[2][c], qa += sa[c] * sa[c];
  }
  RigidRecord record(const double b[3][3]) const {
    RigidRecord rec{};
    if (area == 0) return rec;
    double sb[3], qb = 0;
    for (int c = 0; c < 3; ++c) sb[c] = b[0][c] + b[1][c] + b[2][c];
    rec.area = area;
    for (int c = 0; c < 3; ++c) rec.p0[c] = area * sa[c] / 3.0, rec.pk[c] = area * sb[c] / 3.0;
    for (int x = 0; x < 3; ++x)
      for (int y = 0; y < 3; ++y) rec.m[3 * x + y] = s * (a[0][x] * b[0][y] + a[1][x] * b[1][y] + a[2][x] * b[2][y] + sa[x] * sb[y]);
    for (int m = 0; m < 3; ++m)
      for (int c = 0; c < 3; ++c) qb += b[m][c] * b[m][c];
    for (int c = 0; c < 3; ++c) qb += sb[c] * sb[c];
    rec.q = s * (qa + qb);
    return rec;
  }
};

// The centroids that the records are centred at, the rest pose's and every frame's, so that the
// centring inside each record does not cancel large offsets.
struct Centring {
  std::array<double, 3> rest;
  std::vector<std::array<double, 3>> frames;  // F
  explicit Centring(const MeshAnimation& a) : rest(centroid(a.rest)), frames(a.frame_count()) {
    for (size_t k = 0; k < frames.size(); ++k) frames[k] = centroid(a.frame(k));
  }
};

#if defined(__x86_64__)
// RestTriangle::record for frames k .. k+3 of triangle t, one frame per lane: each lane does the
// scalar code's operations in its order (no FMA: the target has none), so the records are the
// scalar ones bit for bit. A single triangle's records are recomputed whenever the merge loop
// needs them (the clustering stores none), so this runs in the serial loop.
__attribute__((target("avx2"))) void four_frame_records(const MeshAnimation& a, size_t t, const Centring& c,
                                                        const RestTriangle& rest, size_t k, RigidRecord out[4]) {
  __m256d b[3][3], sb[3];
  for (int m = 0; m < 3; ++m) {
    const size_t v = 3 * size_t(a.triangles[3 * t + size_t(m)]);
    for (int d = 0; d < 3; ++d) {
      const __m256d f = _mm256_setr_pd(a.frame(k)[v + size_t(d)], a.frame(k + 1)[v + size_t(d)],
                                       a.frame(k + 2)[v + size_t(d)], a.frame(k + 3)[v + size_t(d)]);
      const __m256d centre = _mm256_setr_pd(c.frames[k][size_t(d)], c.frames[k + 1][size_t(d)], c.frames[k + 2][size_t(d)],
                                            c.frames[k + 3][size_t(d)]);
      b[m][d] = _mm256_sub_pd(f, centre);
    }
  }
  for (int d = 0; d < 3; ++d) sb[d] = _mm256_add_pd(_mm256_add_pd(b[0][d], b[1][d]), b[2][d]);
  const __m256d area = _mm256_set1_pd(rest.area), s = _mm256_set1_pd(rest.s), three = _mm256_set1_pd(3.0);
  alignas(32) double field[17][4];
  _mm256_store_pd(field[0], area);
  for (int d = 0; d < 3; ++d) {
    _mm256_store_pd(field[1 + d], _mm256_set1_pd(rest.area * rest.sa[d] / 3.0));
    _mm256_store_pd(field[4 + d], _mm256_div_pd(_mm256_mul_pd(area, sb[d]), three));
  }
  for (int x = 0; x < 3; ++x)
    for (int y = 0; y < 3; ++y) {
      __m256d sum = _mm256_mul_pd(_mm256_set1_pd(rest.a[0][x]), b[0][y]);
      sum = _mm256_add_pd(sum, _mm256_mul_pd(_mm256_set1_pd(rest.a[1][x]), b[1][y]));
      sum = _mm256_add_pd(sum, _mm256_mul_pd(_mm256_set1_pd(rest.a[2][x]), b[2][y]));
      sum = _mm256_add_pd(sum, _mm256_mul_pd(_mm256_set1_pd(rest.sa[x]), sb[y]));
      _mm256_store_pd(field[7 + 3 * x + y], _mm256_mul_pd(s, sum));
    }
  __m256d qb = _mm256_setzero_pd();
  for (int m = 0; m < 3; ++m)
    for (int d = 0; d < 3; ++d) qb = _mm256_add_pd(qb, _mm256_mul_pd(b[m][d], b[m][d]));
  for (int d = 0; d < 3; ++d) qb = _mm256_add_pd(qb, _mm256_mul_pd(sb[d], sb[d]));
  _mm256_store_pd(field[16], _mm256_mul_pd(s, _mm256_add_pd(_mm256_set1_pd(rest.qa), qb)));
  for (int l = 0; l < 4; ++l) {
    double* r = reinterpret_cast<double*>(&out[l]);
    for (int f = 0; f < 17; ++f) r[f] = field[f][l];
  }
}
#endif

// Calls visit(k, record) with triangle t's record in every frame k of [kb, ke) (all frames by
// default), on centred positions.
template <class Visit>
void for_each_frame_record(const MeshAnimation& a, size_t t, const Centring& c, Visit&& visit, size_t kb = 0,
                           size_t ke = size_t(-1)) {
  double ra[3][3];
  for (int m = 0; m < 3; ++m)
    for (int d = 0; d < 3; ++d) ra[m][d] = a.rest[3 * a.triangles[3 * t + size_t(m)] + size_t(d)] - c.rest[size_t(d)];
  const RestTriangle rest(ra);
  ke = std::min(ke, a.frame_count());
  size_t k = kb;
#if defined(__x86_64__)
  if (rest.area > 0 && detail::cpu_has_avx2())
    for (; k + 4 <= ke; k += 4) {
      RigidRecord four[4];
      four_frame_records(a, t, c, rest, k, four);
      for (size_t l = 0; l < 4; ++l) visit(k + l, four[l]);
    }
#endif
  for (; k < ke; ++k) {
    const float* f = a.frame(k).data();
    double rb[3][3];
    for (int m = 0; m < 3; ++m)
      for (int d = 0; d < 3; ++d) rb[m][d] = f[3 * a.triangles[3 * t + size_t(m)] + size_t(d)] - c.frames[k][size_t(d)];
    visit(k, rest.record(rb));
  }
}

// Each triangle's own rigid error summed over frames (T): a triangle that stretches is not rigid
// by itself.
void triangle_errors(const MeshAnimation& a, const Centring& c, int threads, std::vector<double>& error) {
  const size_t T = a.triangle_count(), F = a.frame_count();
  detail::parallel_for(T, threads, [&](size_t b, size_t e) {
    std::vector<RigidRecord> rec(F);
    for (size_t t = b; t < e; ++t) {
      for_each_frame_record(a, t, c, [&](size_t k, const RigidRecord& r) { rec[k] = r; });
      double own = 0, frame_error[64];
      for (size_t k = 0; k < F; k += 64) {
        const size_t n = std::min<size_t>(64, F - k);
        rigid_errors(&rec[k], n, frame_error);
        for (size_t f = 0; f < n; ++f) own += frame_error[f];
      }
      error[t] = own;
    }
  });
}

// Triangle pairs that share a mesh edge, each pair once with t0 < t1, in a deterministic order.
std::vector<std::pair<uint32_t, uint32_t>> dual_edges(const std::vector<uint32_t>& tris) {
  const size_t T = tris.size() / 3;
  std::vector<std::pair<uint64_t, uint32_t>> half;  // (undirected edge key, triangle)
  half.reserve(3 * T);
  for (size_t t = 0; t < T; ++t)
    for (int e = 0; e < 3; ++e) {
      uint64_t u = tris[3 * t + size_t(e)], v = tris[3 * t + size_t((e + 1) % 3)];
      if (u == v) continue;
      if (u > v) std::swap(u, v);
      half.push_back({(u << 32) | v, uint32_t(t)});
    }
  std::sort(half.begin(), half.end());
  std::vector<std::pair<uint32_t, uint32_t>> edges;
  for (size_t b = 0; b < half.size();) {
    size_t e = b;
    while (e < half.size() && half[e].first == half[b].first) ++e;
    for (size_t x = b; x < e; ++x)
      for (size_t y = x + 1; y < e; ++y)
        if (half[x].second != half[y].second)
          edges.push_back({std::min(half[x].second, half[y].second), std::max(half[x].second, half[y].second)});
    b = e;
  }
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  return edges;
}

// The triangle pairs the merges and the Lloyd sweeps may join: those sharing an edge, and across
// each bridge between separate pieces (piece_bridges.h) the first triangle of one end with the
// first of the other, so that touching pieces merge by cost like one surface instead of only as
// wholes after every piece has become one cluster. Sorted, each pair once, (x, y) with x < y.
std::vector<std::pair<uint32_t, uint32_t>> adjacent_triangles(const MeshAnimation& a) {
  std::vector<std::pair<uint32_t, uint32_t>> edges = dual_edges(a.triangles);
  const PieceBridges bridges = piece_bridges(a);
  if (bridges.pairs.empty()) return edges;
  const size_t T = a.triangle_count();
  std::vector<uint32_t> first(a.vertex_count(), uint32_t(T));
  for (size_t n = 3 * T; n-- > 0;) first[a.triangles[n]] = uint32_t(n / 3);
  for (auto [u, v] : bridges.pairs) {
    const uint32_t x = first[u], y = first[v];
    if (x != y && x < T && y < T) edges.push_back({std::min(x, y), std::max(x, y)});
  }
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  return edges;
}

// Frames of a merge cost evaluated per step of the lazy evaluation.
constexpr size_t kFramesPerEvaluation = 8;

struct Candidate {
  double cost;
  uint32_t a, b;         // a < b
  uint32_t va, vb;       // versions of a and b when the cost was computed
  bool exact;            // false: `cost` is only a lower bound, not yet fully evaluated
  uint32_t done = 0;     // frames of E(a ∪ b) evaluated so far (summed in `partial`)
  double partial = 0;
  bool operator>(const Candidate& o) const {
    if (cost != o.cost) return cost > o.cost;
    if (exact != o.exact) return exact;  // evaluate bounds before accepting an equal exact cost
    if (a != o.a) return a > o.a;
    return b > o.b;
  }
};


}  // namespace

double triangle_error(const MeshAnimation& a, size_t t, const std::vector<RigidTransform>& tr, size_t J, uint32_t j) {
  const uint32_t* v = &a.triangles[3 * t];
  const float* r[3] = {&a.rest[3 * v[0]], &a.rest[3 * v[1]], &a.rest[3 * v[2]]};
  double e1[3], e2[3];
  for (int c = 0; c < 3; ++c) e1[c] = double(r[1][c]) - r[0][c], e2[c] = double(r[2][c]) - r[0][c];
  const double cx = e1[1] * e2[2] - e1[2] * e2[1], cy = e1[2] * e2[0] - e1[0] * e2[2], cz = e1[0] * e2[1] - e1[1] * e2[0];
  const double area = 0.5 * std::sqrt(cx * cx + cy * cy + cz * cz);
  if (!(area > 0)) return 0.0;
  double total = 0;
  for (size_t k = 0; k < a.frame_count(); ++k) {
    const RigidTransform& x = tr[k * J + j];
    double R[9];
    detail::rotation_matrix(x, R);
    const float* f = a.frame(k).data();
    // The residual is linear over the triangle: ∫|d|² = (A/12)(Σ|d_m|² + |Σ d_m|²).
    double sum[3] = {0, 0, 0}, sq = 0;
    for (int m = 0; m < 3; ++m)
      for (int c = 0; c < 3; ++c) {
        double d = R[3 * c] * r[m][0] + R[3 * c + 1] * r[m][1] + R[3 * c + 2] * r[m][2] + x.translation[size_t(c)] - f[3 * v[m] + size_t(c)];
        sum[c] += d;
        sq += d * d;
      }
    total += area / 12.0 * (sq + sum[0] * sum[0] + sum[1] * sum[1] + sum[2] * sum[2]);
  }
  return total;
}

std::vector<uint32_t> labels_after(const std::vector<MergeStep>& hierarchy, size_t steps, size_t triangle_count) {
  std::vector<uint32_t> root(triangle_count);
  std::iota(root.begin(), root.end(), 0u);
  auto find = [&](uint32_t x) {
    while (root[x] != x) x = root[x] = root[root[x]];
    return x;
  };
  for (size_t s = 0; s < std::min(steps, hierarchy.size()); ++s) root[find(hierarchy[s].b)] = find(hierarchy[s].a);
  std::vector<uint32_t> labels(triangle_count);
  std::unordered_map<uint32_t, uint32_t> remap;
  for (size_t t = 0; t < triangle_count; ++t) {
    auto [it, fresh] = remap.try_emplace(find(uint32_t(t)), uint32_t(remap.size()));
    labels[t] = it->second;
  }
  return labels;
}

std::vector<RigidTransform> fit_cluster_transforms(const MeshAnimation& a, const std::vector<uint32_t>& labels,
                                                   size_t J, int threads) {
  const size_t T = a.triangle_count(), F = a.frame_count();
  const auto c0 = centroid(a.rest);
  std::vector<RigidTransform> out(F * J);
  detail::parallel_for(F, threads, [&](size_t kb, size_t ke) {
    std::vector<RigidRecord> acc(J);
    for (size_t k = kb; k < ke; ++k) {
      std::fill(acc.begin(), acc.end(), RigidRecord{});
      const auto ck = centroid(a.frame(k));
      const float* f = a.frame(k).data();
      for (size_t t = 0; t < T; ++t) {
        double ra[3][3], rb[3][3];
        for (int m = 0; m < 3; ++m)
          for (int d = 0; d < 3; ++d) {
            size_t v = 3 * a.triangles[3 * t + size_t(m)] + size_t(d);
            ra[m][d] = a.rest[v] - c0[size_t(d)];
            rb[m][d] = f[v] - ck[size_t(d)];
          }
        acc[labels[t]] += triangle_record(ra, rb);
      }
      for (size_t j = 0; j < J; ++j) {
        out[k * J + j] = detail::uncentred(rigid_transform(acc[j]), c0.data(), ck.data());
      }
    }
  }, 1);
  return out;
}

Result<ClusteringResult> cluster_faces(const MeshAnimation& a, const ClusteringOptions& options,
                                       const ProgressFn& progress) {
  const size_t T = a.triangle_count(), F = a.frame_count();
  if (T == 0) return Error{a.name + ": no triangles to cluster"};
  if (F == 0) return Error{a.name + ": no frames to cluster"};
  if (options.target_clusters < 1) return Error{"clustering: the bone count must be at least 1"};
  const size_t target = std::min<size_t>(size_t(options.target_clusters), T);

  std::vector<double> error(T, 0.0);
  const Centring centring(a);
  triangle_errors(a, centring, options.threads, error);
  RecordPool pool(F);
  std::vector<uint32_t> slot(T, RecordPool::kNone);  // cluster -> its records' slot, kNone: one triangle
  // Cluster c's records of frames [kb, ke), at the returned pointer: its slot's, or a single
  // triangle's computed into `buffer` (F records).
  auto frames_of = [&](uint32_t c, size_t kb, size_t ke, std::vector<RigidRecord>& buffer) -> const RigidRecord* {
    if (slot[c] != RecordPool::kNone) return pool.records(slot[c]) + kb;
    for_each_frame_record(a, c, centring, [&](size_t k, const RigidRecord& r) { buffer[k - kb] = r; }, kb, ke);
    return buffer.data();
  };
  auto materialize = [&](uint32_t c) {
    if (slot[c] != RecordPool::kNone) return;
    slot[c] = pool.acquire();
    RigidRecord* out = pool.records(slot[c]);
    for_each_frame_record(a, c, centring, [&](size_t k, const RigidRecord& r) { out[k] = r; });
  };
  std::vector<RigidRecord> buffer_x(F), buffer_y(F);
  // `cached_x`: a single triangle whose records `bx` already holds for frames [kb, ke) (the edge
  // pass visits each triangle's edges in a row), or kNone.
  auto merged_cost_with = [&](uint32_t x, uint32_t y, size_t kb, size_t ke, std::vector<RigidRecord>& bx,
                              std::vector<RigidRecord>& by, uint32_t* cached_x = nullptr) {
    ke = std::min(ke, F);
    const RigidRecord* rx = cached_x && *cached_x == x ? bx.data() : frames_of(x, kb, ke, bx);
    if (cached_x) *cached_x = slot[x] == RecordPool::kNone ? x : RecordPool::kNone;
    const RigidRecord* ry = frames_of(y, kb, ke, by);
    double e = 0, frame_error[64];
    for (size_t k = kb; k < ke; k += 64) {
      const size_t n = std::min<size_t>(64, ke - k);
      merged_rigid_errors(rx + (k - kb), ry + (k - kb), n, frame_error);
      for (size_t f = 0; f < n; ++f) e += frame_error[f];
    }
    return e;
  };
  auto merged_cost = [&](uint32_t x, uint32_t y, size_t kb = 0, size_t ke = size_t(-1)) {
    return merged_cost_with(x, y, kb, ke, buffer_x, buffer_y);
  };
  auto cost_of = [&](uint32_t x, uint32_t y, double merged) {
    return options.cost == MergeCost::kMergedError ? merged : merged - error[x] - error[y];
  };
  std::vector<std::vector<uint32_t>> nbr(T);
  const auto edges = adjacent_triangles(a);
  for (auto [x, y] : edges) nbr[x].push_back(y), nbr[y].push_back(x);
  std::vector<double> edge_cost(edges.size());
  detail::parallel_for(edges.size(), options.threads, [&](size_t b, size_t e) {
    std::vector<RigidRecord> bx(F), by(F);
    uint32_t cached = RecordPool::kNone;
    for (size_t n = b; n < e; ++n) edge_cost[n] = merged_cost_with(edges[n].first, edges[n].second, 0, F, bx, by, &cached);
  });

  std::vector<uint32_t> version(T, 0);
  std::vector<char> alive(T, 1);
  std::priority_queue<Candidate, std::vector<Candidate>, std::greater<Candidate>> heap;
  for (size_t n = 0; n < edges.size(); ++n) {
    auto [x, y] = edges[n];
    heap.push({cost_of(x, y, edge_cost[n]), x, y, 0, 0, true});
  }

  ClusteringResult result;
  size_t clusters = T;
  const size_t merges_needed = T - target;
  std::vector<uint32_t> merged_nbrs;

  // When components run out of adjacent merges, each cluster gets its nearest other clusters (by
  // rest centroid) as candidates: the documented last-resort rule for disconnected meshes.
  auto add_nearest_candidates = [&]() {
    std::vector<uint32_t> live;
    for (uint32_t c = 0; c < T; ++c) if (alive[c]) live.push_back(c);
    std::vector<std::array<double, 3>> cen(live.size());
    for (size_t n = 0; n < live.size(); ++n) {
      const RigidRecord& r = *frames_of(live[n], 0, 1, buffer_x);
      for (int d = 0; d < 3; ++d) cen[n][size_t(d)] = r.area > 0 ? r.p0[d] / r.area : 0.0;
    }
    const size_t K = std::min<size_t>(4, live.size() - 1);
    for (size_t n = 0; n < live.size(); ++n) {
      std::vector<std::pair<double, uint32_t>> d;
      d.reserve(live.size());
      for (size_t m = 0; m < live.size(); ++m) {
        if (m == n) continue;
        double s = 0;
        for (int c = 0; c < 3; ++c) s += (cen[n][size_t(c)] - cen[m][size_t(c)]) * (cen[n][size_t(c)] - cen[m][size_t(c)]);
        d.push_back({s, live[m]});
      }
      std::partial_sort(d.begin(), d.begin() + long(K), d.end());
      for (size_t m = 0; m < K; ++m) {
        uint32_t x = live[n], y = d[m].second;
        if (std::find(nbr[x].begin(), nbr[x].end(), y) != nbr[x].end()) continue;
        nbr[x].push_back(y);
        nbr[y].push_back(x);
        uint32_t lo = std::min(x, y), hi = std::max(x, y);
        heap.push({cost_of(lo, hi, merged_cost(lo, hi)), lo, hi, version[lo], version[hi], true});
      }
    }
  };

  bool non_adjacent_phase = false;
  while (clusters > target) {
    if (heap.empty()) {
      add_nearest_candidates();
      non_adjacent_phase = true;
      if (heap.empty()) break;
      continue;
    }
    Candidate c = heap.top();
    heap.pop();
    if (!alive[c.a] || !alive[c.b] || version[c.a] != c.va || version[c.b] != c.vb) continue;
    if (!c.exact) {
      // Lazy evaluation: the bound reached the top, so now the cost is worth computing. With the
      // merged error as the cost, every frame's error is >= 0, so a partial sum over the first
      // frames is itself a bound: evaluate a few frames at a time, and stop as soon as the bound
      // passes the next candidate's.
      const size_t chunk = options.cost == MergeCost::kMergedError ? kFramesPerEvaluation : F;
      const double floor = error[c.a] + error[c.b];
      // A single triangle that reaches a lazy evaluation sits next to a growing cluster and is
      // evaluated again and again: its records are worth keeping.
      materialize(c.a), materialize(c.b);
      while (true) {
        const size_t ke = std::min(F, size_t(c.done) + chunk);
        c.partial += merged_cost(c.a, c.b, c.done, ke);
        c.done = uint32_t(ke);
        if (c.done == F) {
          c.cost = cost_of(c.a, c.b, c.partial);
          c.exact = true;
          break;
        }
        c.cost = std::max(c.partial, floor);
        if (!heap.empty() && c.cost > heap.top().cost) break;
      }
      heap.push(c);
      continue;
    }
    if (options.max_merge_cost >= 0 && c.cost > options.max_merge_cost) break;
    // Merge b into a.
    // a's records become a + b (the same sums in either order: floating addition commutes), in
    // a slot that a or b already had, else in a new one; a slot b leaves goes back to the pool.
    if (slot[c.a] != RecordPool::kNone) {
      RigidRecord* ra = pool.records(slot[c.a]);
      const RigidRecord* rb = frames_of(c.b, 0, F, buffer_y);
      for (size_t k = 0; k < F; ++k) ra[k] += rb[k];
      if (slot[c.b] != RecordPool::kNone) pool.release(slot[c.b]), slot[c.b] = RecordPool::kNone;
    } else if (slot[c.b] != RecordPool::kNone) {
      RigidRecord* rb = pool.records(slot[c.b]);
      const RigidRecord* ra = frames_of(c.a, 0, F, buffer_x);
      for (size_t k = 0; k < F; ++k) rb[k] += ra[k];
      slot[c.a] = slot[c.b], slot[c.b] = RecordPool::kNone;
    } else {
      const RigidRecord* ra = frames_of(c.a, 0, F, buffer_x);
      const RigidRecord* rb = frames_of(c.b, 0, F, buffer_y);
      slot[c.a] = pool.acquire();
      RigidRecord* out = pool.records(slot[c.a]);
      for (size_t k = 0; k < F; ++k) out[k] = ra[k], out[k] += rb[k];
    }
    error[c.a] = options.cost == MergeCost::kMergedError ? c.cost : c.cost + error[c.a] + error[c.b];
    alive[c.b] = 0;
    ++version[c.a];
    --clusters;
    result.hierarchy.push_back({c.a, c.b, c.cost});
    if (non_adjacent_phase) ++result.non_adjacent_merges;

    merged_nbrs.clear();
    for (uint32_t n : nbr[c.a]) if (n != c.b && alive[n]) merged_nbrs.push_back(n);
    for (uint32_t n : nbr[c.b]) if (n != c.a && alive[n]) merged_nbrs.push_back(n);
    std::sort(merged_nbrs.begin(), merged_nbrs.end());
    merged_nbrs.erase(std::unique(merged_nbrs.begin(), merged_nbrs.end()), merged_nbrs.end());
    nbr[c.a] = merged_nbrs;
    std::vector<uint32_t>().swap(nbr[c.b]);
    for (uint32_t n : merged_nbrs) {
      auto& l = nbr[n];
      l.erase(std::remove_if(l.begin(), l.end(), [&](uint32_t x) { return x == c.b || !alive[x]; }), l.end());
      if (std::find(l.begin(), l.end(), c.a) == l.end()) l.push_back(c.a);
      uint32_t lo = std::min(c.a, n), hi = std::max(c.a, n);
      // E(A ∪ B) >= E(A) + E(B): the best single fit of the union is no better than separate fits.
      // Most candidates go stale before they reach the top, so push the bound and evaluate lazily.
      const double bound = options.cost == MergeCost::kMergedError ? error[lo] + error[hi] : 0.0;
      heap.push({bound, lo, hi, version[lo], version[hi], false});
    }
    if (progress && (result.hierarchy.size() % 256 == 0 || clusters == target)) {
      if (!progress("clustering", double(result.hierarchy.size()) / double(merges_needed)))
        return Error{a.name + ": clustering cancelled"};
    }
  }

  result.labels = labels_after(result.hierarchy, result.hierarchy.size(), T);
  const size_t J = size_t(*std::max_element(result.labels.begin(), result.labels.end())) + 1;
  // Every surviving cluster id is the first triangle it started from, so triangle c's label names
  // the records that the merges summed at c. Copy them out (J x F, bone-major).
  std::vector<RigidRecord> crec(J * F);
  for (uint32_t c = 0; c < T; ++c)
    if (alive[c]) {
      const RigidRecord* r = frames_of(c, 0, F, buffer_x);
      std::copy(r, r + F, &crec[size_t(result.labels[c]) * F]);
    }
  // Transforms and the total error straight from the records: J x F small solves instead of T x F
  // triangle integrals.
  auto fit_from_records = [&] {
    result.transforms.assign(F * J, RigidTransform{});
    detail::parallel_for(J, options.threads, [&](size_t jb, size_t je) {
      for (size_t j = jb; j < je; ++j)
        for (size_t k = 0; k < F; ++k) result.transforms[k * J + j] = detail::uncentred(rigid_transform(crec[j * F + k]), centring.rest.data(), centring.frames[k].data());
    }, 1);
  };
  auto records_error = [&] {
    std::vector<double> e(J, 0.0);
    detail::parallel_for(J, options.threads, [&](size_t jb, size_t je) {
      for (size_t j = jb; j < je; ++j)
        for (size_t k = 0; k < F; ++k) e[j] += rigid_error(crec[j * F + k]);
    }, 1);
    return e;
  };
  fit_from_records();
  std::vector<double> cluster_error = records_error();
  double current = std::accumulate(cluster_error.begin(), cluster_error.end(), 0.0);
  result.error_before_lloyd = current;

  // Lloyd sweeps: Jacobi-style (every move decided from the same transforms), so the result does
  // not depend on the thread count. Only triangles on a cluster boundary can move.
  std::vector<uint32_t> adj_begin(T + 1, 0), adj;
  for (auto [x, y] : edges) ++adj_begin[x + 1], ++adj_begin[y + 1];
  for (size_t t = 0; t < T; ++t) adj_begin[t + 1] += adj_begin[t];
  adj.resize(adj_begin[T]);
  {
    std::vector<uint32_t> fill(adj_begin.begin(), adj_begin.end() - 1);
    for (auto [x, y] : edges) adj[fill[x]++] = y, adj[fill[y]++] = x;
  }
  // Adds (sign +1) or removes (-1) triangle t's records to cluster j's.
  auto move_records = [&](size_t t, uint32_t j, double sign) {
    for_each_frame_record(a, t, centring, [&](size_t k, const RigidRecord& r) { crec[size_t(j) * F + k].add_scaled(r, sign); });
  };
  for (int sweep = 0; sweep < options.lloyd_sweeps; ++sweep) {
    std::vector<uint32_t> boundary;
    for (size_t t = 0; t < T; ++t)
      for (uint32_t n = adj_begin[t]; n < adj_begin[t + 1]; ++n)
        if (result.labels[adj[n]] != result.labels[t]) {
          boundary.push_back(uint32_t(t));
          break;
        }
    std::vector<uint32_t> next = result.labels;
    detail::parallel_for(boundary.size(), options.threads, [&](size_t b, size_t e) {
      for (size_t n = b; n < e; ++n) {
        const size_t t = boundary[n];
        double best = triangle_error(a, t, result.transforms, J, result.labels[t]);
        for (uint32_t x = adj_begin[t]; x < adj_begin[t + 1]; ++x) {
          uint32_t c = result.labels[adj[x]];
          if (c == next[t]) continue;
          double err = triangle_error(a, t, result.transforms, J, c);
          // A clear margin avoids flip-flopping between equally good clusters.
          if (err < best * (1 - 1e-9)) best = err, next[t] = c;
        }
      }
    });
    // Never empty a cluster: it would silently drop a bone.
    std::vector<size_t> count(J, 0);
    for (uint32_t l : next) ++count[l];
    for (size_t t = 0; t < T; ++t)
      if (count[result.labels[t]] == 0) next[t] = result.labels[t], ++count[next[t]];
    std::vector<uint32_t> moved;
    for (size_t t = 0; t < T; ++t)
      if (next[t] != result.labels[t]) moved.push_back(uint32_t(t));
    if (moved.empty()) break;
    const std::vector<RigidRecord> saved_records = crec;
    const std::vector<RigidTransform> saved_transforms = result.transforms;
    for (uint32_t t : moved) move_records(t, result.labels[t], -1.0), move_records(t, next[t], +1.0);
    fit_from_records();
    std::vector<double> err = records_error();
    const double total = std::accumulate(err.begin(), err.end(), 0.0);
    if (!(total < current)) {  // keep the error non-increasing
      crec = saved_records;
      result.transforms = saved_transforms;
      break;
    }
    current = total;
    cluster_error = std::move(err);
    result.labels = std::move(next);
    result.lloyd_moves += int(moved.size());
  }
  result.errors = std::move(cluster_error);
  return result;
}

}  // namespace ossify::encoder
