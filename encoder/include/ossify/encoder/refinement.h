// Beyond the paper: alternate (a) every bone's rigid transform per frame given the weights (a
// closed-form weighted Horn fit to the residual left by the other bones) and (b) the weights given
// the transforms, until the error stops improving. Index letters: i vertex, j bone, k frame.
#pragma once

#include <vector>

#include "ossify/encoder/rigid_record.h"
#include "ossify/encoder/skin_weights.h"
#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/progress.h"
#include "ossify/formats/result.h"

namespace ossify::encoder {

struct RefineOptions {
  int max_iterations = 40;            // 0 gives the paper's pipeline alone
  double min_relative_improvement = 1e-3;
  SkinningOptions skinning;
};

struct RefineReport {
  // Σ_k Σ_i ‖v − v′‖² before the first and after every iteration; with locality enforced, the last
  // entry is after the final locality pass (which may raise it slightly).
  std::vector<double> squared_error;
  double error_before_locality = 0;
  int iterations = 0;
};

// Σ_k Σ_i ‖Σ_s w_is (R_jk v_i + t_jk) − v_ik‖² for a skin and F x J transforms.
double skinning_squared_error(const MeshAnimation& animation, const SkinWeights& skin,
                              const std::vector<RigidTransform>& transforms, size_t bone_count, int threads = 0);

// Refines `transforms` (F x J) and `skin` in place. The error never increases across an
// iteration: one that would raise it is undone and ends the loop. With locality enforced, a final
// pass validates the weights and refits the transforms to them. Errors: cancelled via `progress`.
Result<RefineReport> refine_rig(const MeshAnimation& animation, const std::vector<uint32_t>& labels, size_t bone_count,
                                std::vector<RigidTransform>& transforms, SkinWeights& skin, const RefineOptions& options,
                                const ProgressFn& progress = {});

}  // namespace ossify::encoder
