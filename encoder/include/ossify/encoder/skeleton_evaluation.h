// Measures an extracted skeleton against a true one (issue 5's figures): which true bone each
// extracted bone stands for, how many true parent-child edges the tree recovers, and how far its
// joints sit from the true joints. Index letters: i vertex, j extracted bone, b true bone.
#pragma once

#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/rig.h"

namespace ossify::encoder {

// A true skeleton as the evaluation needs it: per-vertex true weights over B bones, the tree, and
// where each bone meets its parent (rest pose).
struct TrueSkeleton {
  size_t bone_count = 0;               // B
  std::vector<uint16_t> vertex_bones;  // V x 4
  std::vector<float> vertex_weights;   // V x 4
  std::vector<int32_t> parents;        // B, -1 for a root
  std::vector<float> joint_positions;  // B x 3: where bone b meets its parent
};

// From a glTF skin baked by the readers: joint c meets its parent at c's bind position.
TrueSkeleton true_skeleton_from_reference(const ReferenceSkeleton& reference);

// The motion decides which true bones can be told apart: only the true bones that some extracted
// bone matches ("exercised") are compared. The true tree is contracted onto them: an exercised
// bone's parent becomes its nearest exercised ancestor, and they meet where the bone meets its own
// parent. An extracted tree edge recovers a contracted edge when it joins bones matched to its two ends.
// A contracted edge holds a chain of true joints (the child's own, then one for each unexercised
// bone up to the contracted parent). The extracted bones cut that chain at one of those joints,
// and which one the weight overlap cannot tell (a foot bone that took in the toes matches the toes),
// so an extracted joint is measured against the nearest joint of its chain.
struct SkeletonComparison {
  std::vector<int32_t> match;     // J: the true bone with the largest weight overlap Σ_i w_ij·w_ib
  size_t exercised_edges = 0;     // edges of the contracted true tree
  size_t recovered_edges = 0;     // contracted edges that an extracted tree edge joins
  double edge_recovery = 0;       // recovered / exercised (1 when nothing is exercised)
  double mean_joint_error = 0;    // over the recovered edges: |q_j − nearest chain joint| / rest diagonal
  double max_joint_error = 0;
  double strict_mean_joint_error = 0;  // the same against the child's own joint only
};

// Compares `rig` (its skin, parents and joints) with `truth` over the same vertices.
SkeletonComparison compare_skeletons(const Rig& rig, const TrueSkeleton& truth);

}  // namespace ossify::encoder
