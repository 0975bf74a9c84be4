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
  bool kept_rotations = false;        // which of the two attaching steps the kept result started from
};

// Refits `transforms` (F x J), `skin`, `labels` (T) and `attached.joints` so that every joint
// stays attached. Two runs, each from its own way of attaching, and the better end is kept:
//   - attach by refitting, top-down, each bone's rotation about the joint where its (refitted)
//     parent carries it, Horn's problem on its own share of the residual;
//   - or attach by keeping every rotation and moving only the translations.
// Then each run alternates, while the squared error falls by at least
// `min_relative_improvement` (up to max_iterations):
//   (a) the transforms, by the per-bone refit when it lowers the error, else by the exact
//       minimiser over each bone's local rotation in turn (rotating its whole subtree about its
//       joint; the root moves everything rigidly);
//   (b) the joints, each bone's by 3x3 least squares with the rotations fixed, lightly damped and
//       kept inside the box of its two bones' vertices, kept when they lower the error;
//   (c) the weights, with locality if `skinning` enforces it, kept only when they fit better.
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
