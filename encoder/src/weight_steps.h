// Two safeguards of the refinement's weight step (private to the encoder): the merge that keeps
// a weight step that the locality rule made worse from ending the loop, and the extrapolation
// that carries the alternation on along its last step. Index letters: i vertex, j bone, k frame.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "ossify/encoder/mesh_edges.h"
#include "ossify/encoder/rigid_record.h"
#include "ossify/encoder/skin_weights.h"
#include "ossify/formats/mesh_animation.h"

namespace ossify::encoder::detail {

// Σ_k ‖Σ_s w_is (R_jk v_i + t_jk) − v_ik‖² for every vertex i (V values); `transforms` F x J.
std::vector<double> vertex_squared_errors(const MeshAnimation& animation, const SkinWeights& skin,
                                          const std::vector<RigidTransform>& transforms, size_t bone_count, int threads = 0);

// Merges a weight step into the skin before it. `old` meets the locality rule for the triangle
// labels `labels` (T) and the mesh edges `edges`; `fresh` need not (it may have been solved with
// other labels). Every vertex takes whichever of its two weight sets fits it better for
// `transforms`; then, until the rule holds, a vertex with an invalid fresh weight goes back to
// its old weights, and a vertex with an invalid old weight of bone j sends back its neighbours
// that carried j in `old` (restoring the path it had). `old` itself is the fixed point at worst,
// so the result meets the rule for `labels`, fits no vertex worse than `old` does, and so never
// fits worse in total. Writes the merged skin to `out` and returns how many vertices kept their
// fresh weights; 0 (and `out` = old) when none did or the repair did not settle within
// `max_passes` passes.
size_t merge_weight_steps(const MeshAnimation& animation, const std::vector<uint32_t>& labels, size_t bone_count,
                          const MeshEdges& edges, const std::vector<RigidTransform>& transforms, const SkinWeights& old,
                          const SkinWeights& fresh, SkinWeights& out, int threads = 0, int max_passes = 64);

// w + factor (w − w_old), vertex by vertex, on the vertices of `now` with at least two bones whose
// set of bones is the same in `old`; every other vertex keeps `now`'s weights. A vertex's factor
// is cut so that no weight falls below `floor_fraction` of its value in `now` (so no vertex loses
// or gains a bone, and a skin that met the locality rule still does); the weights still sum to 1.
SkinWeights extrapolate_weights(const SkinWeights& now, const SkinWeights& old, double factor, double floor_fraction);

}  // namespace ossify::encoder::detail
