// Stage 1 of the encoder: bones by greedy bottom-up clustering of the triangles that move rigidly
// together (Schaefer & Yuksel §3). Index letters: t triangle, j bone (cluster), k frame.
#pragma once

#include <cstdint>
#include <vector>

#include "ossify/encoder/rigid_record.h"
#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/progress.h"
#include "ossify/formats/result.h"

namespace ossify::encoder {

enum class MergeCost {
  kMergedError,    // E(A ∪ B): the paper's reading, and the default (it measured better, see docs)
  kErrorIncrease,  // E(A ∪ B) - E(A) - E(B)
};

struct ClusteringOptions {
  int target_clusters = 30;   // stop when this many clusters remain (>= 1)
  // Stop earlier when the cheapest merge would cost more than this (in squared scene units times
  // area, summed over frames); < 0 disables the threshold.
  double max_merge_cost = -1;
  MergeCost cost = MergeCost::kMergedError;
  // Lloyd-style sweeps after the merges: each moves every triangle to the adjacent cluster whose
  // transforms fit it best, then refits the transforms. The total error never increases.
  int lloyd_sweeps = 4;
  int threads = 0;            // 0: all cores. The result does not depend on it.
};

// One step of the merge hierarchy: clusters `a` and `b` (ids of the step's inputs) became cluster
// `a`. Replaying the first n steps over one cluster per triangle gives T - n clusters.
struct MergeStep {
  uint32_t a, b;
  double cost;
};

struct ClusteringResult {
  std::vector<uint32_t> labels;             // T: cluster of each triangle, 0..J-1, ordered by first triangle
  std::vector<RigidTransform> transforms;   // F x J, frame-major: the best rigid fit of each cluster
  std::vector<double> errors;               // J: integrated rigid error summed over frames
  std::vector<MergeStep> hierarchy;         // every merge performed, in order
  int non_adjacent_merges = 0;              // merges across components (the last-resort rule)
  int lloyd_moves = 0;                      // triangles moved by the Lloyd sweeps
  double error_before_lloyd = 0;            // total error after the merges alone
};

// Clusters the triangles of `animation`. Deterministic for a given input and options.
// Errors: no triangles, target_clusters < 1, or cancelled through `progress`.
Result<ClusteringResult> cluster_faces(const MeshAnimation& animation, const ClusteringOptions& options,
                                       const ProgressFn& progress = {});

// Labels (0..J-1, ordered by first triangle) after replaying the first `steps` merges of a
// hierarchy over `triangle_count` singleton clusters.
std::vector<uint32_t> labels_after(const std::vector<MergeStep>& hierarchy, size_t steps, size_t triangle_count);

// The exact integrated error Σ_k ∫ |R_jk p0 + t_jk - pk|² of triangle t under cluster j's
// transforms (F x J, frame-major).
double triangle_error(const MeshAnimation& animation, size_t t, const std::vector<RigidTransform>& transforms,
                      size_t cluster_count, uint32_t j);

// Per-frame rigid records of each cluster (F x J) and the best transforms, for given labels.
// Frames are centred at the mesh centroid internally; the transforms are in scene coordinates.
std::vector<RigidTransform> fit_cluster_transforms(const MeshAnimation& animation, const std::vector<uint32_t>& labels,
                                                   size_t cluster_count, int threads = 0);

}  // namespace ossify::encoder
