// The transform step's frame sums (private to the encoder, exposed for its tests).
#pragma once

#include <cstddef>
#include <vector>

#include "ossify/encoder/skin_weights.h"
#include "ossify/formats/mesh_animation.h"

namespace ossify::encoder::detail {

// D (F x J x 12): D_jk = Σ_i w_ij v_ik ṽ_iᵀ, the 3x4 row-major sum over the vertices, in index
// order, of bone j's weight times frame k's position times the homogeneous rest position
// ṽ_i = (v_i, 1). Every entry is the same double whatever the thread count or the CPU.
std::vector<double> frame_bone_sums(const MeshAnimation& animation, const SkinWeights& skin, size_t bone_count, int threads);

}  // namespace ossify::encoder::detail
