// The refinement's two safeguards of its weight step (encoder/src/weight_steps.h): the merge of a
// failed step into the skin before it, and the extrapolation of a kept step.
#include <gtest/gtest.h>

#include <numeric>
#include <string>

#include "ossify/encoder/face_clustering.h"
#include "ossify/encoder/mesh_edges.h"
#include "ossify/encoder/refinement.h"
#include "ossify/encoder/skin_weights.h"
#include "ossify/formats/load_animation.h"
#include "../encoder/src/weight_steps.h"
#include "locality_check.h"
#include "synthetic.h"
#include "test_support.h"

using namespace ossify;
using namespace ossify::encoder;
using ossify::test::weights_breaking_locality;

namespace {

double total(const std::vector<double>& v) { return std::accumulate(v.begin(), v.end(), 0.0); }

// A tube of 6 rigid parts clustered into 4 bones, its weights solved (they meet the rule for the
// clustering's labels), and the transforms refitted to those weights: the state a weight step
// starts from.
struct StepStart {
  MeshAnimation a;
  size_t J = 4;
  std::vector<uint32_t> labels;
  std::vector<RigidTransform> tr;
  SkinWeights skin;
};
StepStart step_start() {
  StepStart s;
  s.a = test::jointed_tube(6, 24);
  auto c = cluster_faces(s.a, {.target_clusters = int(s.J)});
  EXPECT_TRUE(c) << c.message();
  s.labels = c->labels;
  s.skin = solve_skin_weights(s.a, s.labels, s.J, c->transforms, SkinningOptions{});
  auto fit = fit_transforms(s.a, s.skin, s.J);
  EXPECT_TRUE(fit) << fit.message();
  s.tr = fit->transforms;
  return s;
}

}  // namespace

// The merge's promise, on a step solved with other labels: every triangle of the tube's first
// third given to the last bone, so that the fresh weights put that bone where the old labels give
// it no path. The merged skin meets the rule for the old labels, fits no vertex worse than the old
// skin, keeps the fresh weights somewhere, and so fits closer in total.
TEST(WeightSteps, AMergedStepMeetsTheRuleAndFitsNoVertexWorse) {
  StepStart s = step_start();
  ASSERT_EQ(weights_breaking_locality(s.a, s.labels, s.J, s.skin), 0u);
  std::vector<uint32_t> moved = s.labels;
  for (size_t f = 0; f < moved.size() / 3; ++f) moved[f] = uint32_t(s.J - 1);
  const SkinWeights fresh = solve_skin_weights(s.a, moved, s.J, s.tr, SkinningOptions{}, &s.skin);
  ASSERT_GT(weights_breaking_locality(s.a, s.labels, s.J, fresh), 0u) << "the fresh step must break the old labels' rule";
  const MeshEdges edges = mesh_edges(s.a);
  SkinWeights merged;
  const size_t kept = detail::merge_weight_steps(s.a, s.labels, s.J, edges, s.tr, s.skin, fresh, merged);
  EXPECT_GT(kept, 0u);
  EXPECT_LT(kept, s.a.vertex_count());
  EXPECT_EQ(weights_breaking_locality(s.a, s.labels, s.J, merged), 0u);
  const std::vector<double> before = detail::vertex_squared_errors(s.a, s.skin, s.tr, s.J);
  const std::vector<double> after = detail::vertex_squared_errors(s.a, merged, s.tr, s.J);
  for (size_t i = 0; i < before.size(); ++i) ASSERT_LE(after[i], before[i]) << "vertex " << i;
  EXPECT_LT(total(after), total(before));
  EXPECT_NEAR(total(after), skinning_squared_error(s.a, merged, s.tr, s.J), 1e-9 * total(before));
  // Merged with itself, a skin stays as it is: no vertex fits better.
  SkinWeights same;
  EXPECT_EQ(detail::merge_weight_steps(s.a, s.labels, s.J, edges, s.tr, s.skin, s.skin, same), 0u);
  EXPECT_EQ(same.weights, s.skin.weights);
}

// The extrapolation moves only vertices whose bones stay the same, keeps every weight above three
// quarters of its value and the sum at 1, and is w + f (w − w_old) exactly where that bound does
// not bite.
TEST(WeightSteps, ExtrapolationKeepsEveryVertexsBones) {
  SkinWeights old, now;
  // Vertex 0: bones 2 and 5 in both (in another slot order). Vertex 1: bone 3 alone. Vertex 2:
  // bones 1, 4 now, 1, 6 before. Vertex 3: bones 0, 1, 2, a step that the floor cuts.
  old.bones = {5, 2, 0, 0, 3, 0, 0, 0, 1, 6, 0, 0, 0, 1, 2, 0};
  old.weights = {0.4, 0.6, 0, 0, 1, 0, 0, 0, 0.5, 0.5, 0, 0, 0.2, 0.3, 0.5, 0};
  now.bones = {2, 5, 0, 0, 3, 0, 0, 0, 1, 4, 0, 0, 0, 1, 2, 0};
  now.weights = {0.5, 0.5, 0, 0, 1, 0, 0, 0, 0.7, 0.3, 0, 0, 0.1, 0.3, 0.6, 0};
  const SkinWeights out = detail::extrapolate_weights(now, old, 0.5, 0.75);
  EXPECT_EQ(out.bones, now.bones);
  EXPECT_NEAR(out.weights[0], 0.5 + 0.5 * (0.5 - 0.6), 1e-15);
  EXPECT_NEAR(out.weights[1], 0.5 + 0.5 * (0.5 - 0.4), 1e-15);
  for (size_t x = 4; x < 12; ++x) EXPECT_EQ(out.weights[x], now.weights[x]) << x;
  // Vertex 3's bone 0 went 0.2 -> 0.1: a factor of 0.5 would take it to 0.05, under 0.075.
  EXPECT_NEAR(out.weights[12], 0.075, 1e-15);
  for (size_t i = 0; i < 4; ++i) {
    double sum = 0;
    for (size_t s = 0; s < 4; ++s) {
      sum += out.weights[4 * i + s];
      EXPECT_GE(out.weights[4 * i + s], 0.75 * now.weights[4 * i + s] - 1e-15);
      EXPECT_EQ(out.weights[4 * i + s] > 0, now.weights[4 * i + s] > 0);
    }
    EXPECT_NEAR(sum, 1.0, 1e-15) << "vertex " << i;
  }
}

// What the extrapolation is for: the alternation converges linearly, and slowly where bones share
// vertices. The Fox's Walk (bundled, welded) at 24 bones without locality, from its clustering:
// after 40 iterations the plain loop is at 37.7, the extrapolated one at 21.9 (the plain loop
// needs about 150 iterations for that). Both traces never rise.
Result<MeshAnimation> bundled_fox_walk() {
  LoadOptions lo;
  lo.clip = "Walk";
  lo.weld = true;
  return load_mesh_animation(std::string(OSSIFY_SOURCE_DIR) + "/samples/data/Fox.glb", lo);
}

// refine_rig on `a` from its clustering into J bones, with `change` applied to the defaults.
template <class Change>
Result<RefineReport> refine_from_clustering(const MeshAnimation& a, size_t J, Change change) {
  auto c = cluster_faces(a, {.target_clusters = int(J)});
  if (!c) return c.error();
  RefineOptions ro;
  change(ro);
  std::vector<uint32_t> labels = c->labels;
  std::vector<RigidTransform> tr = c->transforms;
  SkinWeights skin = solve_skin_weights(a, labels, J, tr, ro.skinning);
  return refine_rig(a, labels, J, tr, skin, ro);
}

TEST(WeightSteps, ExtrapolationCutsTheIterationsTheAlternationNeeds) {
  auto a = bundled_fox_walk();
  ASSERT_TRUE(a) << a.message();
  double end[2];
  for (bool on : {false, true}) {
    auto r = refine_from_clustering(*a, 24, [&](RefineOptions& ro) {
      ro.extrapolate = on;
      ro.skinning.enforce_locality = false;
    });
    ASSERT_TRUE(r) << r.message();
    EXPECT_EQ(r->iterations, 40) << (on ? "extrapolated" : "plain");
    for (size_t n = 1; n < r->squared_error.size(); ++n) ASSERT_LE(r->squared_error[n], r->squared_error[n - 1]);
    end[on] = r->squared_error.back();
  }
  std::printf("Fox Walk 24 bones, 40 iterations without locality: plain %.2f, extrapolated %.2f\n", end[0], end[1]);
  EXPECT_LT(end[1], 0.7 * end[0]);
}

// The lock that merge_failed_steps removes: on the Fox's Walk at 24 bones with locality, the plain
// loop ends at its first failed weight step (measured: after 25 iterations, at 42.7), while the
// merged steps carry it on to its iteration cap (30.1), never raising the error.
TEST(WeightSteps, AMergedStepDoesNotEndTheRefinement) {
  auto a = bundled_fox_walk();
  ASSERT_TRUE(a) << a.message();
  auto plain = refine_from_clustering(*a, 24, [](RefineOptions&) {});
  auto merged = refine_from_clustering(*a, 24, [](RefineOptions& ro) { ro.merge_failed_steps = true; });
  ASSERT_TRUE(plain && merged);
  std::printf("Fox Walk 24 bones: plain %d iterations (%s) at %.2f, merged %d (%s) at %.2f\n", plain->iterations,
              refine_stop_name(plain->stop), plain->squared_error.back(), merged->iterations, refine_stop_name(merged->stop),
              merged->squared_error.back());
  EXPECT_EQ(plain->stop, RefineStop::kWeightStepFailed);
  EXPECT_NE(merged->stop, RefineStop::kWeightStepFailed);
  EXPECT_GT(merged->iterations, plain->iterations);
  for (size_t n = 1; n < merged->squared_error.size(); ++n) ASSERT_LE(merged->squared_error[n], merged->squared_error[n - 1]);
  EXPECT_LT(merged->squared_error.back(), 0.8 * plain->squared_error.back());
}
