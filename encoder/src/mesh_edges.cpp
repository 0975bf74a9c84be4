#include "ossify/encoder/mesh_edges.h"

#include <algorithm>

#include "ossify/encoder/piece_bridges.h"
#include "parallel.h"

namespace ossify::encoder {

MeshEdges mesh_edges(const MeshAnimation& a, int threads) {
  const size_t V = a.vertex_count(), T = a.triangle_count();
  MeshEdges out;
  out.begin.assign(V + 1, 0);
  std::vector<uint32_t>& nbr = out.neighbours;
  out.bridges = piece_bridges(a).pairs;
  nbr.resize(6 * T + 2 * out.bridges.size());
  // Each triangle gives its corners two neighbours, and each bridge its ends one; the short lists
  // are then sorted and made unique in place.
  std::vector<uint32_t> at(V + 1, 0);
  for (size_t n = 0; n < 3 * T; ++n) at[a.triangles[n] + 1] += 2;
  for (auto [u, v] : out.bridges) ++at[u + 1], ++at[v + 1];
  for (size_t i = 0; i < V; ++i) at[i + 1] += at[i];
  std::vector<uint32_t> fill(at.begin(), at.end() - 1);
  for (size_t f = 0; f < T; ++f)
    for (int m = 0; m < 3; ++m) {
      const uint32_t u = a.triangles[3 * f + size_t(m)], v = a.triangles[3 * f + size_t((m + 1) % 3)],
                     w = a.triangles[3 * f + size_t((m + 2) % 3)];
      nbr[fill[u]++] = v, nbr[fill[u]++] = w;
    }
  for (auto [u, v] : out.bridges) nbr[fill[u]++] = v, nbr[fill[v]++] = u;
  // Each vertex's list sorted and made unique in place, in parallel; then packed in order.
  std::vector<uint32_t> kept(V);
  detail::parallel_for(V, threads, [&](size_t b, size_t e) {
    for (size_t i = b; i < e; ++i) {
      auto first = nbr.begin() + at[i], last = nbr.begin() + at[i + 1];
      std::sort(first, last);
      last = std::remove(first, std::unique(first, last), uint32_t(i));
      kept[i] = uint32_t(last - first);
    }
  }, 1024);
  uint32_t packed = 0;
  for (size_t i = 0; i < V; ++i) {
    if (packed != at[i]) std::copy(nbr.begin() + at[i], nbr.begin() + at[i] + kept[i], nbr.begin() + packed);  // packed < at[i]
    packed += kept[i];
    out.begin[i + 1] = packed;
  }
  nbr.resize(packed);
  return out;
}

}  // namespace ossify::encoder
