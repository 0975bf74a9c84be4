// Beyond the paper, after Le & Deng (2014): a refit that keeps every child's joint attached to its
// parent in every frame, R_jk q_j + t_jk = R_pk q_j + t_pk. Each bone's local translation is then
// the constant rest offset q_j − q_p (fixed bone lengths): the clean skeleton an animator expects,
// and constant translation tracks in the rig file. The price is the error the constraint adds.
// Index letters: i vertex, j bone, k frame.
#pragma once

#include <cstdint>
#include <vector>

#include "ossify/encoder/rigid_record.h"
#include "ossify/encoder/skin_weights.h"
#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/progress.h"
#include "ossify/formats/result.h"

namespace ossify::encoder {

// The skeleton the refit keeps: parents (J, −1 for the one root), rest joints (J x 3, where each
// bone meets its parent) and the bones in topological order (J, parents first).
struct AttachedJoints {
  std::vector<int32_t> parents;
  std::vector<double> joints;
  std::vector<uint32_t> order;
};

struct JointRefitReport {
  double free_squared_error = 0;      // before: the refined rig, joints unattached
  std::vector<double> squared_error;  // after attaching (step 1), then every iteration (never rising)
  int iterations = 0;
};

// Refits `transforms` (F x J), `skin` and `labels` (T) so that every joint stays attached.
//   1. Attach: top-down, each bone refits its rotation about the joint where its (refitted)
//      parent carries it, and takes the translation that keeps the joint there.
//   2. Alternate, while the squared error falls by at least `min_relative_improvement` (up to
//      max_iterations): (a) the transforms, by step 1 again when that lowers the error, else by
//      the exact minimiser over each bone's local rotation in turn (rotating its whole subtree
//      about its joint; the root moves everything rigidly); then the joints, each bone's by
//      exact (lightly damped) least squares with the rotations fixed, kept when they lower the
//      error; (b) the weights, with locality if `skinning` enforces it, kept only when they fit
//      better. `attached.joints` comes back moved.
// Errors: `attached` is mis-sized, has no single root, or is not in topological order; cancelled
// via `progress`.
Result<JointRefitReport> attach_joints(const MeshAnimation& animation, std::vector<uint32_t>& labels, size_t bone_count,
                                       AttachedJoints& attached, std::vector<RigidTransform>& transforms,
                                       SkinWeights& skin, const SkinningOptions& skinning, int max_iterations = 20,
                                       double min_relative_improvement = 1e-3, const ProgressFn& progress = {});

// The largest |R_jk q_j + t_jk − (R_pk q_j + t_pk)| over every child j and frame k: 0 up to
// round-off after attach_joints.
double joint_detachment(const AttachedJoints& attached, const std::vector<RigidTransform>& transforms, size_t bone_count);

}  // namespace ossify::encoder
