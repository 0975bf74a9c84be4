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
  // Σ_k Σ_i ‖v − v′‖² before the first and after every iteration: never increasing.
  std::vector<double> squared_error;
  int iterations = 0;
};

// Σ_k Σ_i ‖Σ_s w_is (R_jk v_i + t_jk) − v_ik‖² for a skin and F x J transforms.
double skinning_squared_error(const MeshAnimation& animation, const SkinWeights& skin,
                              const std::vector<RigidTransform>& transforms, size_t bone_count, int threads = 0);

// Refines `transforms` (F x J), `skin` and `labels` (T) in place. Each iteration fits the
// transforms to the weights, moves every triangle to the bone that carries most of its weight
// (the locality rule's seeds follow the bones), and re-solves the weights with locality enforced
// (when it is on). A vertex keeps its previous weights where the new solve fits it worse. The
// error never increases across an iteration: a weight step that would raise it is retried with
// the old labels, then dropped (the transform step alone is an exact minimiser); after
// kMaxFailedWeightSteps in a row, or a relative gain below `min_relative_improvement`, it stops.
// Errors: cancelled via `progress`.
Result<RefineReport> refine_rig(const MeshAnimation& animation, std::vector<uint32_t>& labels, size_t bone_count,
                                std::vector<RigidTransform>& transforms, SkinWeights& skin, const RefineOptions& options,
                                const ProgressFn& progress = {});

}  // namespace ossify::encoder
