// How far any bone motion can take a skin that is held: the bound behind `ossify add-clip`'s
// `erms_affine_bound`. Index letters: i vertex, j bone, k frame.
#pragma once

#include <cstddef>
#include <vector>

#include "ossify/encoder/skin_weights.h"
#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/result.h"

namespace ossify::encoder {

// Per frame k, min over affine maps A_jk (3x4, any J of them) of Σ_i ‖Σ_s w_is A_jk ṽ_i − v_ik‖²,
// ṽ_i = (v_i, 1) the rest position: F values, in squared scene units. Rigid transforms are affine
// maps, so no fit of rigid bone transforms with this skin (fit_transforms, or any other) has a
// smaller error in any frame; where the bound itself is above a target, only another skin can
// reach it. Each frame is a linear least-squares problem in 12J unknowns that shares one 4J x 4J
// normal matrix over the frames, block-sparse (bones that share no vertex do not meet in it); it is
// factored once (sparse LDLᵀ, with a ridge of 1e-12 of its largest diagonal entry, so that
// directions no vertex constrains stay at zero), and the value is the error of that actual affine
// fit, within rounding of the optimum. Errors: a skin that does not match the animation or names a
// bone ≥ bone_count.
Result<std::vector<double>> affine_bound_squared_errors(const MeshAnimation& animation, const SkinWeights& skin,
                                                        size_t bone_count);


}  // namespace ossify::encoder
