// Stage 3 of the encoder: a hierarchical skeleton from bones and weights (Schaefer & Yuksel §5–7):
// connectivity by a maximum spanning tree, joints by regularised least squares, the root nearest
// the centre of mass, bones in topological order. Index letters: i vertex, j bone, k frame.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "ossify/encoder/rigid_record.h"
#include "ossify/encoder/skin_weights.h"
#include "ossify/formats/mesh_animation.h"

namespace ossify::encoder {

struct SkeletonOptions {
  // λ = joint_regularization · σ_max(Σ_k D_kᵀ D_k). Each eigen-direction of the joint's least
  // squares keeps σ²/(σ² + λ²) of its step from the prior ĉ, so the prior fixes only the
  // ill-conditioned ones (a hinge axis, joints that barely move). 3e-2 measured best on the true
  // skeletons of CesiumMan, Fox and cheburashka (tests/test_skeleton.cpp).
  double joint_regularization = 3e-2;
};

struct Skeleton {
  std::vector<int32_t> parents;  // J, in the input bone numbering; -1 for the root
  std::vector<double> joints;    // J x 3, rest joint position (where bone j meets its parent)
  uint32_t root = 0;
  std::vector<uint32_t> order;   // J: bones in topological (breadth-first from the root) order
  int joined_components = 0;     // edges added between bones that share no vertex (nearest rule)
  int regularized_joints = 0;    // times λ was raised to bring a joint inside its bones' box
};

// Connectivity: each vertex adds α_j to the edge (its heaviest bone, j) for every other bone j it
// carries (the paper), and each such edge's sum is divided by m² + 1e-6, m the two bones'
// pivot_mismatch over the rest diagonal; then the maximum spanning tree. A part that shares skin
// with several bones hangs from the one it turns about.
// Bone centroids are the weight-averaged rest positions of the vertices carrying each bone. Bones
// that share no vertex are joined at the nearest pair of centroids. A joint that falls outside the
// bounding box of its two bones' vertices gets λ raised tenfold until it is inside (else ĉ). The root is the bone whose
// centroid is nearest the area-weighted centroid of the rest surface.
Skeleton build_skeleton(const MeshAnimation& animation, const SkinWeights& skin, size_t bone_count,
                        const std::vector<RigidTransform>& transforms, const SkeletonOptions& options = {});

// How far bones a and b are from turning about one point: the RMS over frames of
// ‖(R_ak q + t_ak) − (R_bk q + t_bk)‖ at q = solve_joint(transforms, bone_count, a, b, prior,
// regularization), in scene units. 0 for two bones that turn about a fixed joint; `transforms`
// is F x J, frame-major.
double pivot_mismatch(const std::vector<RigidTransform>& transforms, size_t bone_count, uint32_t a, uint32_t b,
                      const std::array<double, 3>& prior, double regularization);

// The joint between bones a and b: argmin_q Σ_k ‖(R_ak q + t_ak) − (R_bk q + t_bk)‖² + λ‖q − ĉ‖².
// Exposed for tests.
std::array<double, 3> solve_joint(const std::vector<RigidTransform>& transforms, size_t bone_count, uint32_t a, uint32_t b,
                                  const std::array<double, 3>& prior, double regularization);

}  // namespace ossify::encoder
