// The locality rule checked from its definition, for the tests of the encoder's weight steps.
#pragma once

#include <cstddef>
#include <cstdint>
#include <set>
#include <vector>

#include "ossify/encoder/skin_weights.h"
#include "ossify/formats/mesh_animation.h"

namespace ossify::test {

// The locality rule checked from its definition, one bone at a time: every weight on bone j sits
// on a vertex joined to one of j's triangles (by `labels`) through vertices that all carry j. A
// vertex on no triangle is exempt (it is joined to nothing). Returns how many (vertex, bone)
// weights break it.
inline size_t weights_breaking_locality(const MeshAnimation& a, const std::vector<uint32_t>& labels, size_t J,
                                        const encoder::SkinWeights& skin) {
  const size_t V = a.vertex_count();
  std::vector<std::set<uint32_t>> next(V);
  for (size_t f = 0; f < a.triangle_count(); ++f)
    for (int m = 0; m < 3; ++m)
      for (int n = 0; n < 3; ++n)
        if (m != n) next[a.triangles[3 * f + size_t(m)]].insert(a.triangles[3 * f + size_t(n)]);
  auto carries = [&](size_t i, size_t j) {
    for (int s = 0; s < 4; ++s)
      if (skin.weights[4 * i + size_t(s)] > 0 && skin.bones[4 * i + size_t(s)] == j) return true;
    return false;
  };
  size_t broken = 0;
  for (size_t j = 0; j < J; ++j) {
    std::vector<char> reached(V, 0);
    std::vector<size_t> stack;
    for (size_t f = 0; f < a.triangle_count(); ++f)
      for (int m = 0; m < 3 && labels[f] == j; ++m) {
        const size_t i = a.triangles[3 * f + size_t(m)];
        if (!reached[i] && carries(i, j)) reached[i] = 1, stack.push_back(i);
      }
    while (!stack.empty()) {
      const size_t u = stack.back();
      stack.pop_back();
      for (uint32_t v : next[u])
        if (!reached[v] && carries(v, j)) reached[v] = 1, stack.push_back(v);
    }
    for (size_t i = 0; i < V; ++i) broken += carries(i, j) && !reached[i] && !next[i].empty();
  }
  return broken;
}

}  // namespace ossify::test
