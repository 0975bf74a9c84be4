#include "ossify/encoder/skeleton_evaluation.h"

#include <algorithm>
#include <cmath>
#include <set>

namespace ossify::encoder {

TrueSkeleton true_skeleton_from_reference(const ReferenceSkeleton& r) {
  TrueSkeleton t;
  t.bone_count = r.parents.size();
  t.vertex_bones = r.vertex_joints;
  t.vertex_weights = r.vertex_weights;
  t.parents = r.parents;
  t.joint_positions = r.joint_positions;
  return t;
}

SkeletonComparison compare_skeletons(const Rig& rig, const TrueSkeleton& truth) {
  const size_t V = rig.vertex_count(), J = rig.bone_count(), B = truth.bone_count;
  SkeletonComparison out;
  std::vector<double> overlap(J * B, 0.0);
  for (size_t i = 0; i < V && 4 * i + 3 < truth.vertex_weights.size(); ++i)
    for (int s = 0; s < 4; ++s) {
      const double w = rig.skin_weights[4 * i + size_t(s)];
      if (w <= 0) continue;
      const size_t j = rig.skin_bones[4 * i + size_t(s)];
      for (int u = 0; u < 4; ++u) {
        const double wt = truth.vertex_weights[4 * i + size_t(u)];
        const size_t b = truth.vertex_bones[4 * i + size_t(u)];
        if (wt > 0 && b < B) overlap[j * B + b] += w * wt;
      }
    }
  out.match.assign(J, -1);
  std::vector<uint8_t> exercised(B, 0);
  for (size_t j = 0; j < J; ++j) {
    const auto first = overlap.begin() + long(j * B);
    const auto best = std::max_element(first, first + long(B));
    if (B > 0 && *best > 0) out.match[j] = int32_t(best - first), exercised[size_t(out.match[j])] = 1;
  }
  // The true tree contracted onto the exercised bones.
  std::vector<int32_t> contracted(B, -1);
  for (size_t c = 0; c < B; ++c) {
    if (!exercised[c]) continue;
    int32_t p = truth.parents[c];
    for (size_t guard = 0; p >= 0 && size_t(p) < B && !exercised[size_t(p)] && guard < B; ++guard) p = truth.parents[size_t(p)];
    if (p >= 0 && size_t(p) < B && exercised[size_t(p)]) contracted[c] = p, ++out.exercised_edges;
  }
  const double diag = bounding_box_diagonal(rig.rest_positions);
  std::set<uint32_t> recovered;  // by the child end of the contracted edge
  double error_sum = 0, strict_sum = 0;
  size_t error_count = 0;
  for (size_t j = 0; j < J; ++j) {
    const int32_t p = rig.parents[j];
    if (p < 0 || out.match[j] < 0 || out.match[size_t(p)] < 0 || out.match[j] == out.match[size_t(p)]) continue;
    const uint32_t a = uint32_t(out.match[size_t(p)]), b = uint32_t(out.match[j]);
    const int32_t child = contracted[b] == int32_t(a) ? int32_t(b) : contracted[a] == int32_t(b) ? int32_t(a) : -1;
    if (child < 0) continue;
    recovered.insert(uint32_t(child));
    // The contracted edge stands for the chain of true joints from the child up to its contracted
    // parent: the child's own joint, then one per unexercised bone in between. The extracted
    // bones split that chain at one of them, and overlap does not say which, so the extracted
    // joint is measured against the nearest; `strict` keeps the child's own joint.
    auto distance = [&](size_t bone) {
      double d2 = 0;
      for (int c = 0; c < 3; ++c) {
        const double d = double(rig.joints[3 * j + size_t(c)]) - truth.joint_positions[3 * bone + size_t(c)];
        d2 += d * d;
      }
      return diag > 0 ? std::sqrt(d2) / diag : 0.0;
    };
    const double strict = distance(size_t(child));
    double err = strict;
    const int32_t top = contracted[size_t(child)];
    int32_t u = truth.parents[size_t(child)];
    for (size_t guard = 0; u >= 0 && u != top && size_t(u) < B && guard < B; ++guard, u = truth.parents[size_t(u)])
      err = std::min(err, distance(size_t(u)));
    error_sum += err, strict_sum += strict, ++error_count;
    out.max_joint_error = std::max(out.max_joint_error, err);
  }
  out.recovered_edges = std::min(recovered.size(), out.exercised_edges);
  out.edge_recovery = out.exercised_edges ? double(out.recovered_edges) / double(out.exercised_edges) : 1.0;
  out.mean_joint_error = error_count ? error_sum / double(error_count) : 0.0;
  out.strict_mean_joint_error = error_count ? strict_sum / double(error_count) : 0.0;
  return out;
}

}  // namespace ossify::encoder
