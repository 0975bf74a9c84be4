// Stage 2 of the encoder: per-vertex skin weights for given bone transforms (Schaefer & Yuksel §4),
// with locality enforced. Index letters: i vertex, j bone, k frame.
#pragma once

#include <cstdint>
#include <vector>

#include "ossify/encoder/mesh_edges.h"
#include "ossify/encoder/rigid_record.h"
#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/progress.h"

namespace ossify::encoder {

struct SkinningOptions {
  int max_influences = 4;        // 1..4 non-zero weights per vertex
  bool enforce_locality = true;  // drop weights not connected to their bone's triangles, re-solve
  int extra_best_fit = 4;        // also try the bones that fit the vertex best on their own
  int threads = 0;
};

// V x 4 slots; unused slots have weight 0. Weights are >= 0 and sum to 1.
struct SkinWeights {
  std::vector<uint16_t> bones;   // V x 4
  std::vector<double> weights;   // V x 4
  int locality_rounds = 0;       // rounds of validation until nothing changed
  size_t locality_dropped = 0;   // (vertex, bone) pairs removed by the validation
};

// Minimises Σ_k ‖Σ_j w_j (R_jk v_i + t_jk) − v_ik‖² per vertex, subject to w ≥ 0, Σ w = 1 and at
// most `max_influences` non-zeros, exactly (active-set on the simplex, then a swap search for the
// best support). Candidates: the bones of the vertex's triangles (`labels`, T), their neighbours in
// the cluster adjacency, and the best single-bone fits. `transforms` is F x J, frame-major.
// `previous` (optional): a vertex keeps its previous weights where the new solve fits it worse and
// none of their bones was banned by locality. `edges` (optional): mesh_edges(animation), which the
// locality rule walks; without it each call builds its own.
SkinWeights solve_skin_weights(const MeshAnimation& animation, const std::vector<uint32_t>& labels, size_t bone_count,
                               const std::vector<RigidTransform>& transforms, const SkinningOptions& options,
                               const SkinWeights* previous = nullptr, const MeshEdges* edges = nullptr);

// Re-solves each vertex's weights on the bones it already carries, and keeps the new values only
// where every one of those bones keeps a non-zero weight and the fit improves. No vertex gains or
// loses a bone, so a skin that met the locality rule still does, and the error never rises.
void refit_weights_on_support(const MeshAnimation& animation, size_t bone_count, const std::vector<RigidTransform>& transforms,
                              SkinWeights& skin, int threads = 0);

// Gives each vertex with fewer than `max_influences` bones the one more bone that lowers its error
// most with every weight above zero, among the bones its mesh neighbours (`edges`, from
// mesh_edges) carry that already share a vertex with each of its own. Returns how many vertices
// grew. No vertex loses a bone, so a skin that met the locality rule still does (the neighbour is
// a valid carrier of the new bone); the error for these transforms never rises; and no two bones
// come to share a vertex that shared none before, so the bone graph a skeleton was built from
// keeps its edges. The result does not depend on `threads`.
size_t grow_weights_from_neighbours(const MeshAnimation& animation, size_t bone_count,
                                    const std::vector<RigidTransform>& transforms, SkinWeights& skin, const MeshEdges& edges,
                                    int max_influences = 4, int threads = 0);

// The exact constrained solver for one vertex, exposed for tests: minimises wᵀ G w − 2 hᵀ w over
// the probability simplex restricted to the indices with allowed[j] true. G is n x n row-major,
// symmetric positive semi-definite. Returns w (n).
std::vector<double> solve_simplex_least_squares(const std::vector<double>& G, const std::vector<double>& h, size_t n,
                                                const std::vector<char>& allowed);

}  // namespace ossify::encoder
