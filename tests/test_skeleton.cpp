// The skeleton against true skeletons: glTF characters (CesiumMan, every Fox clip) and the
// cheburashka ground truth (.tgf joints, .DMAT weights). Figures are printed for the notes.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "ossify/encoder/encode.h"
#include "ossify/encoder/skeleton_evaluation.h"
#include "ossify/formats/gltf_bake.h"
#include "test_support.h"

namespace ossify {
namespace {

using encoder::compare_skeletons;
using encoder::SkeletonComparison;

// One of Fox.glb's clips, welded (glTF meshes split their vertices at seams).
Result<MeshAnimation> load_fox_clip(const std::string& path, const char* clip) {
  LoadOptions lo;
  lo.clip = clip;
  lo.weld = true;
  return load_mesh_animation(path, lo);
}

// One Fox clip encoded at `bones` bones twice: with the defaults (but `reseed_rounds`), then with
// `change` applied.
template <class Change>
std::pair<Result<encoder::EncodeResult>, Result<encoder::EncodeResult>> encode_fox_clip_twice(const std::string& path,
                                                                                             const char* clip, int bones,
                                                                                             Change change,
                                                                                             int reseed_rounds = encoder::EncodeOptions{}.reseed_rounds) {
  auto a = load_fox_clip(path, clip);
  if (!a) return {a.error(), a.error()};
  encoder::EncodeOptions o;
  o.bones = bones;
  o.reseed_rounds = reseed_rounds;
  auto first = encoder::encode(*a, o);
  change(o);
  return {std::move(first), encoder::encode(*a, o)};
}

SkeletonComparison encode_and_compare(const MeshAnimation& a, const encoder::TrueSkeleton& truth, int bones,
                                      const char* label, bool attach_joints = false) {
  encoder::EncodeOptions o;
  o.bones = bones;
  o.attach_joints = attach_joints;
  auto r = encoder::encode(a, o);
  EXPECT_TRUE(r) << r.message();
  if (!r) return {};
  const SkeletonComparison c = compare_skeletons(r->rig, truth);
  if (attach_joints) {
    EXPECT_LT(r->metrics.erms, 2.0) << label;
  }
  std::printf("%s, %d bones: %zu of %zu true edges recovered (%.0f%%), joint error mean %.2f%% (own joint only %.2f%%) max %.2f%% of the diagonal, "
              "skeleton stage %.4f s, erms %.3f\n",
              label, bones, c.recovered_edges, c.exercised_edges, 100 * c.edge_recovery, 100 * c.mean_joint_error,
              100 * c.strict_mean_joint_error,
              100 * c.max_joint_error, r->time.skeleton, r->metrics.erms);
  EXPECT_EQ(std::count(r->rig.parents.begin(), r->rig.parents.end(), -1), 1) << "one tree";
  return c;
}

// A true chain 0 -> 1 -> 2 along x (joints at x = 0, 1, 2) over four vertices: one on bone 0,
// one on bone 1, two on bone 2. The extracted rig has two bones: A over vertex 0 and B over the
// other three, so B matches true bone 2 and true bone 1 is contracted away. B's joint at x = 1 is
// where the chain bends between A and B: nearest-on-chain error 0, own-joint error 1 / diagonal.
TEST(SkeletonEvaluation, ContractedEdgeIsMeasuredAgainstTheNearestJointOfItsChain) {
  encoder::TrueSkeleton truth;
  truth.bone_count = 3;
  truth.parents = {-1, 0, 1};
  truth.joint_positions = {0, 0, 0, 1, 0, 0, 2, 0, 0};
  truth.vertex_bones = {0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 2, 0, 0, 0};
  truth.vertex_weights = {1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0};
  Rig rig;
  rig.rest_positions = {0.5f, 0, 0, 1.5f, 0, 0, 2.5f, 0, 0, 3.5f, 0, 0};  // diagonal 3
  rig.parents = {-1, 0};
  rig.joints = {0, 0, 0, 1, 0, 0};
  rig.skin_bones = {0, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0};
  rig.skin_weights = {1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0};
  const SkeletonComparison c = compare_skeletons(rig, truth);
  ASSERT_EQ(c.match, (std::vector<int32_t>{0, 2}));
  EXPECT_EQ(c.exercised_edges, 1u);
  EXPECT_EQ(c.recovered_edges, 1u);
  EXPECT_NEAR(c.mean_joint_error, 0.0, 1e-12);
  EXPECT_NEAR(c.strict_mean_joint_error, 1.0 / 3.0, 1e-6);  // |x = 1 − x = 2| over the diagonal
  // Moved to x = 2.5, the joint is nearest bone 2's own joint, and both measures agree.
  rig.joints[3] = 2.5f;
  const SkeletonComparison d = compare_skeletons(rig, truth);
  EXPECT_NEAR(d.mean_joint_error, 0.5 / 3.0, 1e-6);
  EXPECT_NEAR(d.strict_mean_joint_error, 0.5 / 3.0, 1e-6);
}

TEST(SkeletonData, CesiumManRecoversTheTrueTree) {
  const std::string path = ::ossify::test::bundled_cesium_man();
  auto a = load_mesh_animation(path);
  ASSERT_TRUE(a) << a.message();
  ASSERT_EQ(a->reference.parents.size(), 19u);
  const auto truth = encoder::true_skeleton_from_reference(a->reference);
  const SkeletonComparison c = encode_and_compare(*a, truth, 19, "CesiumMan");
  EXPECT_GE(c.edge_recovery, 0.8);      // issue 5's floors
  EXPECT_LE(c.mean_joint_error, 0.03);
  // Measured on 2026-12-18 with the default round of re-seeding and the light bones restarted:
  // 13 of 15 edges, 0.63% (12 of 14 and 0.81% without re-seeding; 9 of 11 and 2.51% before light
  // bones were restarted; 2.66% before the pivot-weighted tree). A guard under the floor:
  EXPECT_LE(c.mean_joint_error, 0.015);
  // Against each child's own joint only (the foot bone that took in the toes measured at the
  // toes), measured 1.05% (3.45% before the light bones' restarts): a guard, not a target.
  EXPECT_LE(c.strict_mean_joint_error, 0.025);
  // The stage's speed is bench_encoder's to measure, not a test's.
}

TEST(SkeletonData, FoxEveryClip) {
  OSSIFY_REQUIRE_DATA(path, "gltf-Fox/Fox.glb", false);
  // Clips exercise different joints. Measured on 2026-12-18, with the default round of
  // re-seeding: Survey 64% (9 of 14 edges) / 3.4% at erms 0.012 (the fox mostly stands, so many
  // of its bones barely move and their joints are ill-determined), Walk 94% / 1.4%, Run 94% /
  // 1.3%. Without re-seeding, before its trials settled without locality: Survey 62% (10 of 16) /
  // 4.7% at 0.021 (5.6%, 1.8% and 1.4% before the pivot-weighted tree); these bounds guard that. Before idle bones were restarted
  // (EncodeOptions::restart_idle_bones: 7 of Survey's 24 bones and 2 of Walk's carried less than
  // a vertex's weight), Survey was 47% (7 of 15) / 8.2% at erms 0.065 (now 0.021) and Walk 93% /
  // 2.8% at 0.239 (now 0.161). Survey measured 60% / 6.4% while the locality rounds stopped at 8
  // with weights still breaking the rule: its refinement then gave up after 13 iterations at erms
  // 0.217. Until the restarts, a closer fit on this clip had always cost tree edges (re-seeding
  // and support steps did).
  struct Floor {
    const char* clip;
    double edges, joint_error;
  };
  for (const Floor& floor : {Floor{"0", 0.55, 0.07}, Floor{"1", 0.9, 0.025}, Floor{"2", 0.9, 0.02}}) {
    const char* clip = floor.clip;
    auto a = load_fox_clip(path, clip);
    ASSERT_TRUE(a) << a.message();
    const auto truth = encoder::true_skeleton_from_reference(a->reference);
    const std::string label = std::string("Fox clip ") + clip + " (" + a->name + ")";
    const SkeletonComparison c = encode_and_compare(*a, truth, 24, label.c_str());
    EXPECT_GE(c.edge_recovery, floor.edges) << label;
    EXPECT_LE(c.mean_joint_error, floor.joint_error) << label;
  }
}

// All three Fox clips as one character: a skeleton fitted on every clip's motion sees every joint
// move, so it recovers at least as many true edges as the best single clip, with a joint error no
// higher than the single clips' (each single clip encoded here beside it).
TEST(SkeletonData, FoxAllClipsTogetherRecoverTheSkeletonBest) {
  OSSIFY_REQUIRE_DATA(path, "gltf-Fox/Fox.glb", false);
  LoadOptions lo;
  lo.weld = true;
  auto all = load_clips({path}, lo, {"all"});
  ASSERT_TRUE(all) << all.message();
  ASSERT_EQ(all->clips.size(), 3u);
  const auto truth = encoder::true_skeleton_from_reference(all->reference);
  const SkeletonComparison together = encode_and_compare(*all, truth, 24, "Fox, all three clips");
  double best_edges = 0, best_error = 1e9;
  for (const char* clip : {"0", "1", "2"}) {
    auto a = load_fox_clip(path, clip);
    ASSERT_TRUE(a) << a.message();
    const SkeletonComparison c = encode_and_compare(*a, truth, 24, (std::string("Fox clip ") + clip).c_str());
    best_edges = std::max(best_edges, c.edge_recovery);
    best_error = std::min(best_error, c.mean_joint_error);
  }
  EXPECT_GE(together.edge_recovery, best_edges);
  EXPECT_LE(together.mean_joint_error, best_error);
}

// The Fox's Survey at 20 bones leaves two bones that no vertex carries after the refinement (and
// more that carry less than a vertex's weight). They are restarted on the worst-fitted parts (a
// restart can starve another bone, which the next round restarts: 4 rounds, all kept, measured),
// which fits the clip closer (erms 0.080 -> 0.024), and every bone of the rig carries weight.
TEST(SkeletonData, FoxSurveyRestartsItsIdleBones) {
  OSSIFY_REQUIRE_DATA(path, "gltf-Fox/Fox.glb", false);
  // Without re-seeding, whose rounds would restart the idle bones too.
  auto [restarted, kept] = encode_fox_clip_twice(path, "0", 20, [](encoder::EncodeOptions& o) { o.restart_idle_bones = false; }, 0);
  ASSERT_TRUE(kept && restarted);
  auto idle = [](const Rig& rig) {
    std::vector<char> carried(rig.parents.size(), 0);
    for (size_t x = 0; x < rig.skin_weights.size(); ++x)
      if (rig.skin_weights[x] > 0) carried[rig.skin_bones[x]] = 1;
    return std::count(carried.begin(), carried.end(), 0);
  };
  std::printf("Fox Survey, 20 bones: %td idle bones, erms %.4f; restarted: %td idle, erms %.4f (%d of %d rounds kept)\n",
              idle(kept->rig), kept->metrics.erms, idle(restarted->rig), restarted->metrics.erms,
              restarted->idle_restarts ? restarted->idle_restarts->rounds_kept : 0,
              restarted->idle_restarts ? restarted->idle_restarts->rounds_tried : 0);
  EXPECT_GT(idle(kept->rig), 0);
  EXPECT_FALSE(kept->idle_restarts);
  EXPECT_EQ(idle(restarted->rig), 0);
  ASSERT_TRUE(restarted->idle_restarts);
  EXPECT_GE(restarted->idle_restarts->rounds_tried, idle(kept->rig));
  EXPECT_LE(restarted->idle_restarts->rounds_tried, 4);
  EXPECT_FALSE(restarted->reseed);
  EXPECT_LT(restarted->metrics.erms, 0.5 * kept->metrics.erms);
}

// --reseed on a rig with idle bones: the idle restarts run first, from the finished refinement,
// and the rounds start from their rig. Taken from the refinement's early stop, the one round went to
// an idle bone and the clip ended worse than with no re-seeding (erms 0.040 against 0.021, joint
// error 8.5% against 4.7%); now it ends closer (measured 0.0120 against 0.0148 since the trials
// settle without locality; 0.0179 against 0.0212 before).
TEST(SkeletonData, FoxSurveyReseededAfterItsIdleRestartsFitsNoWorse) {
  OSSIFY_REQUIRE_DATA(path, "gltf-Fox/Fox.glb", false);
  auto [plain, reseeded] = encode_fox_clip_twice(path, "0", 24, [](encoder::EncodeOptions& o) { o.reseed_rounds = 1; }, 0);
  ASSERT_TRUE(plain && reseeded);
  ASSERT_TRUE(plain->idle_restarts && reseeded->idle_restarts && reseeded->reseed);
  std::printf("Fox Survey, 24 bones: erms %.4f; with one re-seeding round after %d idle restarts: erms %.4f (%d of %d kept)\n",
              plain->metrics.erms, reseeded->idle_restarts->rounds_kept, reseeded->metrics.erms, reseeded->reseed->rounds_kept,
              reseeded->reseed->rounds_tried);
  EXPECT_LE(reseeded->metrics.erms, plain->metrics.erms);
  // The rounds started from the restarted rig (an error the restarts reached, below where they
  // began). The round can starve a bone in turn, and the restarts after it take it back: then the
  // report's errors go on below the round's (measured: 4 restarts, then the round, then 4 more).
  const std::vector<double>& restarts = reseeded->idle_restarts->squared_error;
  const double from = reseeded->reseed->squared_error.front();
  EXPECT_NE(std::find(restarts.begin(), restarts.end(), from), restarts.end());
  EXPECT_LT(from, restarts.front());
  EXPECT_LE(restarts.back(), reseeded->reseed->squared_error.back());
  auto a = load_fox_clip(path, "0");
  ASSERT_TRUE(a) << a.message();
  const SkeletonComparison c = compare_skeletons(reseeded->rig, encoder::true_skeleton_from_reference(a->reference));
  EXPECT_GE(c.edge_recovery, 0.55);  // FoxEveryClip's floors for this clip
  EXPECT_LE(c.mean_joint_error, 0.07);
}

// --attach-joints on the Fox's walk, where attaching by refitted rotations alone twisted bones
// about joints they do not turn on (erms 3.1) and the joint moves, unbounded, flew joints off by
// hundreds of diagonals. The attached joints depend on the refined rig to its last bits (changing
// only the rounding of the transform step moved the 24-bone figure from 3.5% to 6.5%), so the
// bounds are over nine bone counts, 20 to 28, and mostly on their means. Measured on 2026-12-18,
// with the refinement ending at its first failed weight step (and, in brackets, before, at the
// fourth in a row): edges recovered 80-94%, mean 88.0% (82-94%, 89.6%); mean joint error
// 2.6-6.3% of the diagonal, mean 5.1% (3.4-7.2%, 5.1%); max 7.1-19.4% (9.2-27.8%). At three
// counts, 22 / 24 / 26, a floor of 85% on each held before and failed after at 26 bones (12 of
// 15 edges), while 28 bones failed it before (14 of 17). Since idle bones restart: edges 86-94%,
// mean 90.3%; mean joint error 2.6-5.7%, mean 4.4%; max 7.1-21.0%.
TEST(SkeletonData, FoxWalkWithAttachedJoints) {
  OSSIFY_REQUIRE_DATA(path, "gltf-Fox/Fox.glb", false);
  auto a = load_fox_clip(path, "1");
  ASSERT_TRUE(a) << a.message();
  const auto truth = encoder::true_skeleton_from_reference(a->reference);
  double mean_of_means = 0, mean_recovery = 0;
  const int counts[] = {20, 21, 22, 23, 24, 25, 26, 27, 28};
  const double n = double(std::size(counts));
  for (int bones : counts) {
    const std::string label = "Fox Walk, joints attached, at " + std::to_string(bones);
    const SkeletonComparison c = encode_and_compare(*a, truth, bones, "Fox Walk, joints attached", true);
    EXPECT_GE(c.edge_recovery, 0.75) << label;
    EXPECT_LE(c.mean_joint_error, 0.08) << label;
    EXPECT_LE(c.max_joint_error, 0.35) << label;  // the old failure was hundreds of diagonals
    mean_of_means += c.mean_joint_error / n;
    mean_recovery += c.edge_recovery / n;
  }
  EXPECT_GE(mean_recovery, 0.85);
  EXPECT_LE(mean_of_means, 0.06);
}

// cheburashka.tgf: joint nodes "id x y z", '#', bones "from to", '#'. cheburashka.DMAT: "cols rows"
// then the weights column by column (one column per bone, in .tgf bone order).
encoder::TrueSkeleton read_cheburashka_truth(const std::string& dir, size_t V) {
  encoder::TrueSkeleton t;
  std::ifstream tgf(dir + "/cheburashka.tgf");
  std::string line;
  std::vector<float> nodes;
  while (std::getline(tgf, line) && line.find('#') == std::string::npos) {
    std::istringstream s(line);
    int id;
    float x, y, z;
    if (s >> id >> x >> y >> z) {
      nodes.resize(std::max(nodes.size(), size_t(3 * id)));
      nodes[3 * size_t(id - 1)] = x, nodes[3 * size_t(id - 1) + 1] = y, nodes[3 * size_t(id - 1) + 2] = z;
    }
  }
  std::vector<std::pair<int, int>> bones;
  while (std::getline(tgf, line) && line.find('#') == std::string::npos) {
    std::istringstream s(line);
    int a, b;
    if (s >> a >> b) bones.push_back({a, b});
  }
  t.bone_count = bones.size();
  // A bone's parent is the bone that ends where it starts; bones that start at a node no bone ends
  // at (the star at the torso) hang under the first of them. Each meets its parent at its start.
  int first_root = -1;
  for (size_t e = 0; e < bones.size(); ++e) {
    int parent = -1;
    for (size_t f = 0; f < bones.size(); ++f)
      if (bones[f].second == bones[e].first) parent = int(f);
    if (parent < 0) {
      if (first_root < 0) first_root = int(e);
      else parent = first_root;
    }
    t.parents.push_back(parent);
    const size_t n = size_t(bones[e].first - 1);
    t.joint_positions.insert(t.joint_positions.end(), &nodes[3 * n], &nodes[3 * n] + 3);
  }
  size_t cols = 0;
  const std::vector<double> w = test::load_cheburashka_weights(dir, V, cols);
  EXPECT_EQ(cols, bones.size());
  const size_t rows = w.empty() ? 0 : V;
  t.vertex_bones.assign(4 * V, 0);
  t.vertex_weights.assign(4 * V, 0.0f);
  for (size_t i = 0; i < V && rows == V; ++i) {
    std::vector<std::pair<double, uint16_t>> inf;
    for (size_t b = 0; b < cols; ++b) inf.push_back({w[i * cols + b], uint16_t(b)});
    std::sort(inf.rbegin(), inf.rend());
    for (int s = 0; s < 4 && s < int(inf.size()); ++s)
      t.vertex_bones[4 * i + size_t(s)] = inf[size_t(s)].second, t.vertex_weights[4 * i + size_t(s)] = float(inf[size_t(s)].first);
  }
  return t;
}

TEST(SkeletonData, CheburashkaElevenBoneTree) {
  OSSIFY_REQUIRE_DATA(dir, "cheburashka-gt", true);
  auto a = test::load_cheburashka(dir);
  ASSERT_TRUE(a) << a.message();
  const auto truth = read_cheburashka_truth(dir, a->vertex_count());
  ASSERT_EQ(truth.bone_count, 11u);
  const SkeletonComparison c = encode_and_compare(*a, truth, 11, "cheburashka");
  // Measured 6 of 7 contracted edges and 3.3% (3.8% against each child's own joint) with the
  // default round of re-seeding; 5 of 7 and 4.9% (5.5%) without it, since the tree weighs shared
  // skin by the pivot mismatch (4 of 7, 5.6% and 6.4% before): the clustering finds 8 of the 11
  // true bones (issue 3), so the whole tree is not reached.
  EXPECT_GE(c.edge_recovery, 0.7);
  EXPECT_LE(c.mean_joint_error, 0.055);
}

}  // namespace
}  // namespace ossify
