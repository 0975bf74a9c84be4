// The mesh's vertex adjacency, as the locality rule of the skin weights walks it: the triangles'
// edges, and the bridges between separate pieces (piece_bridges.h). It depends on the rest mesh
// only, so a refinement builds it once and hands it to every weight solve.
// Index letter: i vertex.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "ossify/formats/mesh_animation.h"

namespace ossify::encoder {

// CSR lists: vertex i's neighbours along triangle edges and bridges are
// neighbours[begin[i] .. begin[i+1]), ascending, each once, never i itself. begin has V + 1
// entries. `bridges` lists the bridge pairs among them (PieceBridges::pairs; empty for a connected
// mesh).
struct MeshEdges {
  std::vector<uint32_t> begin;
  std::vector<uint32_t> neighbours;
  std::vector<std::pair<uint32_t, uint32_t>> bridges;
};

// The edges of `animation`'s triangles and its piece bridges (its frames are not read).
// Deterministic at any thread count.
MeshEdges mesh_edges(const MeshAnimation& animation, int threads = 0);

}  // namespace ossify::encoder
