#include "ossify/encoder/piece_bridges.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

namespace ossify::encoder {

namespace {

struct DisjointSets {
  std::vector<uint32_t> parent;
  explicit DisjointSets(size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0u); }
  uint32_t find(uint32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  bool unite(uint32_t x, uint32_t y) {
    x = find(x), y = find(y);
    if (x == y) return false;
    if (x > y) std::swap(x, y);
    parent[y] = x;  // the smaller root wins: the result does not depend on the order of unions
    return true;
  }
};

double distance2(const float* p, const float* q) {
  double s = 0;
  for (int c = 0; c < 3; ++c) s += (double(p[c]) - q[c]) * (double(p[c]) - q[c]);
  return s;
}

}  // namespace

PieceBridges piece_bridges(const MeshAnimation& a) {
  PieceBridges out;
  const size_t V = a.vertex_count(), T = a.triangle_count();
  const float* P = a.rest.data();
  std::vector<char> used(V, 0);
  std::vector<double> longest(V, 0.0);  // each vertex's longest rest edge
  DisjointSets piece(V);
  for (size_t t = 0; t < T; ++t)
    for (int m = 0; m < 3; ++m) {
      const uint32_t u = a.triangles[3 * t + size_t(m)], v = a.triangles[3 * t + size_t((m + 1) % 3)];
      used[u] = 1;
      piece.unite(u, v);
      const double d = std::sqrt(distance2(P + 3 * size_t(u), P + 3 * size_t(v)));
      longest[u] = std::max(longest[u], d), longest[v] = std::max(longest[v], d);
    }
  std::vector<uint32_t> members;  // vertices on a triangle, ascending
  for (uint32_t i = 0; i < V; ++i)
    if (used[i]) members.push_back(i);
  for (uint32_t i : members) out.pieces += piece.find(i) == i;
  if (out.pieces <= 1) return out;

  // Rule 1 on a uniform grid of cells twice the median longest edge: a vertex's radius is at
  // most one cell, so its 27 surrounding cells hold every candidate.
  std::vector<double> sorted;
  for (uint32_t i : members) sorted.push_back(longest[i]);
  std::nth_element(sorted.begin(), sorted.begin() + long(sorted.size() / 2), sorted.end());
  const double cell = 2 * sorted[sorted.size() / 2];
  std::vector<std::pair<uint32_t, uint32_t>>& pairs = out.pairs;
  if (cell > 0 && std::isfinite(cell)) {
    double lo[3], hi[3];
    bounding_box(a.rest, lo, hi);
    auto coord = [&](size_t i, int c) {
      return int64_t(std::floor((double(P[3 * i + size_t(c)]) - lo[c]) / cell));
    };
    constexpr int64_t kSpan = int64_t(1) << 20;  // cells per axis a key can tell apart
    auto key = [&](int64_t x, int64_t y, int64_t z) { return uint64_t((x * kSpan + y) * kSpan + z); };
    bool fits = true;
    for (int c = 0; c < 3; ++c) fits &= (hi[c] - lo[c]) / cell < double(kSpan - 2);
    if (fits) {
      std::vector<std::pair<uint64_t, uint32_t>> grid;
      grid.reserve(members.size());
      for (uint32_t i : members)
        if (std::isfinite(P[3 * size_t(i)]) && std::isfinite(P[3 * size_t(i) + 1]) && std::isfinite(P[3 * size_t(i) + 2]))
          grid.push_back({key(coord(i, 0) + 1, coord(i, 1) + 1, coord(i, 2) + 1), i});
      std::sort(grid.begin(), grid.end());
      for (uint32_t i : members) {
        const double radius = std::min(longest[i], cell);
        double best = radius * radius;
        uint32_t nearest = std::numeric_limits<uint32_t>::max();
        bool finite = true;
        for (int c = 0; c < 3; ++c) finite &= std::isfinite(P[3 * size_t(i) + size_t(c)]);
        if (!finite) continue;  // a non-finite position is near nothing
        const uint32_t mine = piece.find(i);
        const int64_t cx = coord(i, 0) + 1, cy = coord(i, 1) + 1, cz = coord(i, 2) + 1;
        for (int64_t x = cx - 1; x <= cx + 1; ++x)
          for (int64_t y = cy - 1; y <= cy + 1; ++y)
            for (int64_t z = cz - 1; z <= cz + 1; ++z) {
              const uint64_t k = key(x, y, z);
              auto it = std::lower_bound(grid.begin(), grid.end(), std::make_pair(k, uint32_t(0)));
              for (; it != grid.end() && it->first == k; ++it) {
                const uint32_t j = it->second;
                if (piece.find(j) == mine) continue;
                const double d = distance2(P + 3 * size_t(i), P + 3 * size_t(j));
                if (d < best || (d == best && j < nearest)) best = d, nearest = j;
              }
            }
        if (nearest != std::numeric_limits<uint32_t>::max()) pairs.push_back({std::min(i, nearest), std::max(i, nearest)});
      }
      std::sort(pairs.begin(), pairs.end());
      pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
    }
  }
  out.near_pairs = pairs.size();

  // Rule 2: the groups left apart, joined by Prim's algorithm over sampled closest pairs.
  DisjointSets group = piece;
  for (auto [i, j] : pairs) group.unite(i, j);
  std::vector<uint32_t> roots;
  std::vector<uint32_t> group_of(V, 0);
  for (uint32_t i : members)
    if (group.find(i) == i) roots.push_back(i);
  const size_t G = roots.size();
  if (G > 1) {
    std::vector<std::vector<uint32_t>> verts(G);
    {
      std::vector<uint32_t> index(V, 0);
      for (size_t g = 0; g < G; ++g) index[roots[g]] = uint32_t(g);
      for (uint32_t i : members) group_of[i] = index[group.find(i)], verts[group_of[i]].push_back(i);
    }
    const size_t per_group = std::clamp<size_t>(size_t(8192) / G, 1, 32);
    std::vector<std::vector<uint32_t>> sample(G);
    for (size_t g = 0; g < G; ++g) {
      const size_t n = verts[g].size(), s = std::min(n, per_group);
      for (size_t x = 0; x < s; ++x) sample[g].push_back(verts[g][x * n / s]);
    }
    auto sampled = [&](size_t g, size_t h, uint32_t& pi, uint32_t& pj) {
      double best = std::numeric_limits<double>::infinity();
      pi = sample[g][0], pj = sample[h][0];
      for (uint32_t i : sample[g])
        for (uint32_t j : sample[h]) {
          const double d = distance2(P + 3 * size_t(i), P + 3 * size_t(j));
          if (d < best) best = d, pi = i, pj = j;
        }
      return best;
    };
    std::vector<char> in_tree(G, 0);
    std::vector<double> reach(G, std::numeric_limits<double>::infinity());
    std::vector<std::pair<uint32_t, uint32_t>> via(G, {0, 0});
    for (size_t step = 0; step < G; ++step) {
      size_t g = 0;
      if (step > 0) {  // the nearest group outside the tree (any, where distances are not finite)
        g = G;
        for (size_t h = 0; h < G; ++h)
          if (!in_tree[h] && (g == G || reach[h] < reach[g])) g = h;
      }
      in_tree[g] = 1;
      if (step > 0) {
        // The sampled pair, moved to a local closest pair: each end in turn to the vertex of its
        // group nearest the other end.
        auto [i, j] = via[g];
        for (int round = 0; round < 4; ++round) {
          const uint32_t gi = group_of[i], gj = group_of[j];
          uint32_t ni = i, nj = j;
          for (uint32_t x : verts[gi])
            if (distance2(P + 3 * size_t(x), P + 3 * size_t(j)) < distance2(P + 3 * size_t(ni), P + 3 * size_t(j))) ni = x;
          for (uint32_t x : verts[gj])
            if (distance2(P + 3 * size_t(x), P + 3 * size_t(ni)) < distance2(P + 3 * size_t(nj), P + 3 * size_t(ni))) nj = x;
          if (ni == i && nj == j) break;
          i = ni, j = nj;
        }
        pairs.push_back({std::min(i, j), std::max(i, j)});
      }
      for (size_t h = 0; h < G; ++h) {
        if (in_tree[h]) continue;
        uint32_t pi = 0, pj = 0;
        const double d = sampled(g, h, pi, pj);
        if (d < reach[h]) reach[h] = d, via[h] = {pi, pj};
      }
    }
    std::sort(pairs.begin(), pairs.end());
    pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  }
  return out;
}

}  // namespace ossify::encoder
