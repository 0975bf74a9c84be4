// Welding coincident vertices, for unindexed meshes (every triangle with its own 3 vertices) whose
// faces otherwise have no adjacency.
#pragma once

#include <cstdint>
#include <vector>

#include "ossify/formats/mesh_animation.h"

namespace ossify {

struct WeldResult {
  MeshAnimation animation;                 // welded: V' vertices, same triangles remapped
  std::vector<uint32_t> original_to_welded;  // V: welded index of each input vertex
  std::vector<uint32_t> welded_to_original;  // V': the first input vertex of each welded one
};

// Merges vertices whose positions are equal at rest and in every frame (bit-exact after folding
// -0 into +0). Welded vertices keep the order of their first occurrence. The reference skeleton's
// per-vertex data follows that first occurrence; the source link's map is composed with the weld.
WeldResult weld_coincident_vertices(const MeshAnimation& animation);

// Expands per-welded-vertex data (V' x stride) back to the input's order (V x stride).
template <class T>
std::vector<T> unweld(const std::vector<T>& welded, const std::vector<uint32_t>& original_to_welded,
                      size_t stride) {
  std::vector<T> out(original_to_welded.size() * stride);
  for (size_t i = 0; i < original_to_welded.size(); ++i)
    for (size_t c = 0; c < stride; ++c) out[i * stride + c] = welded[original_to_welded[i] * stride + c];
  return out;
}

}  // namespace ossify
