// Levenberg–Marquardt on one frame's bone transforms with the skin held (private to the encoder:
// fit_transforms' last stage). Index letters: i vertex, j bone, k frame.
#pragma once

#include <cstddef>

#include "ossify/encoder/rigid_record.h"
#include "ossify/encoder/skin_weights.h"
#include "ossify/formats/mesh_animation.h"

namespace ossify::encoder::detail {

// Minimises Σ_i ‖Σ_s w_is (R_js v_i + t_js) − v_ik‖² over the J rigid transforms `tr` (J, frame
// k's) from where they are: every step moves all bones together (a rotation about each bone's
// weighted centre and a translation, 6J unknowns, the normal matrix sparse over the pairs of bones
// that share a vertex), damped until it lowers the error. The transform step of the refinement
// moves one bone at a time and converges linearly where bones share vertices; this converges
// quadratically near the minimum. At most `max_steps` accepted steps; stops when a step gains less
// than `min_relative_gain` or no damping makes one lower the error. The frame's squared error at
// the end (never above the start's) and the steps taken.
struct NewtonFrameFit {
  double squared_error = 0;
  int steps = 0;
};
NewtonFrameFit newton_frame_fit(const MeshAnimation& a, const SkinWeights& skin, size_t J, size_t k, RigidTransform* tr,
                                int max_steps, double min_relative_gain);

}  // namespace ossify::encoder::detail
