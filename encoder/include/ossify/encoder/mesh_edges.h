// The mesh's vertex adjacency, as the locality rule of the skin weights walks it. It depends on
// the triangles only, so a refinement builds it once and hands it to every weight solve.
// Index letter: i vertex.
#pragma once

#include <cstdint>
#include <vector>

#include "ossify/formats/mesh_animation.h"

namespace ossify::encoder {

// CSR lists: vertex i's neighbours along triangle edges are neighbours[begin[i] .. begin[i+1]),
// ascending, each once, never i itself. begin has V + 1 entries.
struct MeshEdges {
  std::vector<uint32_t> begin;
  std::vector<uint32_t> neighbours;
};

// The edges of `animation`'s triangles (its frames are not read). Deterministic at any thread
// count.
MeshEdges mesh_edges(const MeshAnimation& animation, int threads = 0);

}  // namespace ossify::encoder
