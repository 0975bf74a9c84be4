// Bridges between the separate pieces of a mesh: the vertex pairs along which the encoder's
// notion of "neighbour" crosses from one connected piece of the triangles to another. Game
// characters are built from pieces (eyes, teeth, clothes, armour, hair cards); without bridges
// the clustering can merge pieces only as wholes and the locality rule of the skin weights can
// never give a piece a bone that has no triangle on it, which locks the fit. Index letter: i vertex.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "ossify/formats/mesh_animation.h"

namespace ossify::encoder {

struct PieceBridges {
  // (i, i'), i < i', ascending, each once; i and i' lie in different pieces of the triangles.
  std::vector<std::pair<uint32_t, uint32_t>> pairs;
  size_t pieces = 0;         // connected pieces of the triangles (vertices on no triangle aside)
  size_t near_pairs = 0;     // of `pairs`, those from the proximity rule (the rest join far pieces)
};

// Bridges of `animation`'s rest mesh (frames are not read):
//   1. near pieces: every vertex is joined to its nearest vertex of another piece when that is no
//      farther than the vertex's own longest rest edge (capped at twice the median of those), so
//      pieces that touch at the mesh's resolution are joined wherever they touch;
//   2. far pieces: the groups that rule 1 leaves apart are joined along a minimum spanning tree of
//      their (sampled, then locally refined) closest vertex pairs, so that the bridged mesh is one
//      connected graph and no piece is ever out of any bone's reach.
// A connected mesh gets no bridges, so everything built on them is unchanged there. Deterministic;
// O(V) expected for rule 1 and O(G² s²) for G groups in rule 2, with s ≤ 32 samples per group
// chosen so that G² s² stays near 2^26.
PieceBridges piece_bridges(const MeshAnimation& animation);

}  // namespace ossify::encoder
