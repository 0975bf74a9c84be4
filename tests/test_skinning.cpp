#include <Eigen/Geometry>
#include <algorithm>
#include <cstring>
#include <filesystem>
#include <functional>
#include <initializer_list>
#include <numeric>
#include <optional>
#include <random>
#include <set>
#include <thread>

#include "ossify/encoder/encode.h"
#include "ossify/encoder/face_clustering.h"
#include "ossify/encoder/refinement.h"
#include "ossify/encoder/skin_weights.h"
#include "ossify/formats/load_animation.h"
#include "ossify/formats/rig_pose.h"
#include "ossify/formats/weld.h"
#include "../encoder/src/available_memory.h"
#include "../encoder/src/frame_bone_sums.h"
#include "../encoder/src/row_product.h"
#include "../encoder/src/small_ldlt.h"
#include "../encoder/src/support_gram.h"
#include "synthetic.h"
#include "ossify/formats/rig_file.h"
#include "ossify/formats/rig_reconstruction.h"
#include "test_support.h"
#include "locality_check.h"

using namespace ossify;
using namespace ossify::encoder;
using ossify::test::weights_breaking_locality;

namespace {

void expect_valid_skin(const Rig& rig) {
  for (size_t i = 0; i < rig.vertex_count(); ++i) {
    double s = 0;
    int nz = 0;
    for (int k = 0; k < 4; ++k) {
      float w = rig.skin_weights[4 * i + size_t(k)];
      ASSERT_GE(w, 0.0f) << "vertex " << i;
      s += w;
      nz += w > 0;
      ASSERT_LT(rig.skin_bones[4 * i + size_t(k)], rig.bone_count());
    }
    ASSERT_NEAR(s, 1.0, 1e-6) << "vertex " << i;
    ASSERT_LE(nz, 4);
    ASSERT_GE(nz, 1);
  }
}

// The same rig on 1 and 2 threads.
void expect_same_at_one_and_two_threads(const MeshAnimation& a, EncodeOptions o) {
  o.threads = 1;
  auto one = encode(a, o);
  o.threads = 2;
  auto two = encode(a, o);
  ASSERT_TRUE(one && two);
  EXPECT_EQ(one->rig.skin_bones, two->rig.skin_bones);
  EXPECT_EQ(one->rig.skin_weights, two->rig.skin_weights);
  EXPECT_EQ(one->rig.rotations, two->rig.rotations);
  EXPECT_EQ(one->rig.translations, two->rig.translations);
}

}  // namespace

TEST(Skinning, SimplexSolverIsOptimal) {
  std::mt19937 rng(21);
  std::normal_distribution<double> g(0, 1);
  std::uniform_real_distribution<double> u(0, 1);
  for (int trial = 0; trial < 40; ++trial) {
    const size_t n = 2 + size_t(trial % 6), rows = 12;
    Eigen::MatrixXd A(rows, n);
    Eigen::VectorXd b(rows);
    for (size_t r = 0; r < rows; ++r) {
      b(Eigen::Index(r)) = g(rng);
      for (size_t c = 0; c < n; ++c) A(Eigen::Index(r), Eigen::Index(c)) = g(rng);
    }
    if (trial % 5 == 0) A.col(1) = A.col(0);  // duplicate bones: a singular G
    Eigen::MatrixXd G = A.transpose() * A;
    Eigen::VectorXd h = A.transpose() * b;
    std::vector<double> Gv(n * n), hv(n);
    for (size_t x = 0; x < n; ++x) {
      hv[x] = h(Eigen::Index(x));
      for (size_t y = 0; y < n; ++y) Gv[x * n + y] = G(Eigen::Index(x), Eigen::Index(y));
    }
    std::vector<double> w = solve_simplex_least_squares(Gv, hv, n, std::vector<char>(n, 1));
    double sum = 0;
    for (double x : w) {
      ASSERT_GE(x, 0.0);
      sum += x;
    }
    ASSERT_NEAR(sum, 1.0, 1e-12);
    Eigen::Map<Eigen::VectorXd> wv(w.data(), Eigen::Index(n));
    // The KKT conditions of min wᵀGw − 2hᵀw on the simplex, exact at an optimum: the gradient
    // 2(Gw − h) takes one value λ on the support and is at least λ off it. Random points of the
    // simplex (below) land 3-8% above the optimum, so only these catch a solver a little off.
    const Eigen::VectorXd grad = 2.0 * (G * wv - h);
    const double scale = 1.0 + G.cwiseAbs().maxCoeff() + h.cwiseAbs().maxCoeff();
    double lambda = 0;
    int support = 0;
    for (size_t x = 0; x < n; ++x)
      if (w[x] > 1e-12) lambda += grad(Eigen::Index(x)), ++support;
    ASSERT_GT(support, 0);
    lambda /= support;
    for (size_t x = 0; x < n; ++x) {
      if (w[x] > 1e-12)
        EXPECT_NEAR(grad(Eigen::Index(x)), lambda, 1e-9 * scale) << "trial " << trial << ", weight " << x;
      else
        EXPECT_GE(grad(Eigen::Index(x)), lambda - 1e-9 * scale) << "trial " << trial << ", weight " << x;
    }
    const double best = (A * wv - b).squaredNorm();
    // No random point of the simplex does better.
    for (int s = 0; s < 2000; ++s) {
      Eigen::VectorXd p(n);
      for (size_t c = 0; c < n; ++c) p(Eigen::Index(c)) = -std::log(u(rng) + 1e-300);
      p /= p.sum();
      ASSERT_GE((A * p - b).squaredNorm(), best - 1e-9) << "trial " << trial;
    }
  }
}

TEST(Skinning, ExactLbsAnimationIsRecovered) {
  MeshAnimation a = test::jointed_tube(3, 10);
  EncodeOptions o;
  o.bones = 3;
  auto r = encode(a, o);
  ASSERT_TRUE(r) << r.message();
  EXPECT_LT(r->metrics.erms, 1e-2);  // 1e-5 of the diagonal: float precision of the stored rig
  expect_valid_skin(r->rig);
}

// A jointed tube made non-rigid, so that there is something to refine: a bulge on every frame.
MeshAnimation bulging_tube() {
  MeshAnimation a = test::jointed_tube(4, 12);
  for (size_t k = 0; k < a.frame_count(); ++k)
    for (size_t i = 0; i < a.vertex_count(); ++i) a.frame(k)[3 * i + 2] *= 1.0f + 0.2f * std::sin(float(k) + a.rest[3 * i]);
  return a;
}

void expect_non_increasing(const std::vector<double>& e) {
  ASSERT_GE(e.size(), 2u);
  for (size_t n = 1; n < e.size(); ++n) EXPECT_LE(e[n], e[n - 1]) << "iteration " << n;
}

TEST(Skinning, RefinementNeverIncreasesTheError) {
  MeshAnimation a = bulging_tube();
  EncodeOptions o;
  o.bones = 3;
  o.enforce_locality = false;
  auto r = encode(a, o);
  ASSERT_TRUE(r) << r.message();
  expect_non_increasing(r->refine.squared_error);
  EXPECT_LT(r->metrics.erms, r->paper_erms);
}

// Refines the bulging tube from its 3-bone clustering, locality on and off, straight through with
// the default options, and again in two runs: the first with first_options(default options, the
// straight run's report), checked by check_first, then one with the default options for the
// iterations left, from the first's extrapolation factor. The two must end identically: same trace, same skin, same transforms.
void expect_stopped_refinement_resumes_exactly(
    const std::function<RefineOptions(const RefineOptions&, const RefineReport&)>& first_options,
    const std::function<void(const RefineReport& whole, const RefineReport& first)>& check_first) {
  MeshAnimation a = bulging_tube();
  const size_t J = 3;
  ClusteringOptions co;
  co.target_clusters = int(J);
  auto clusters = cluster_faces(a, co);
  ASSERT_TRUE(clusters) << clusters.message();
  for (bool locality : {true, false}) {
    SCOPED_TRACE(locality ? "locality on" : "locality off");
    RefineOptions ro;
    ro.skinning.enforce_locality = locality;
    std::vector<uint32_t> labels = clusters->labels, labels2 = labels;
    std::vector<RigidTransform> tr = clusters->transforms, tr2 = tr;
    SkinWeights skin = solve_skin_weights(a, labels, J, tr, ro.skinning), skin2 = skin;
    auto whole = refine_rig(a, labels, J, tr, skin, ro);
    ASSERT_TRUE(whole) << whole.message();
    EXPECT_FALSE(whole->stopped_at_error);
    const RefineOptions stopping = first_options(ro, *whole);
    auto first = refine_rig(a, labels2, J, tr2, skin2, stopping);
    ASSERT_TRUE(first) << first.message();
    check_first(*whole, *first);
    RefineOptions rest = ro;
    rest.max_iterations = ro.max_iterations - first->iterations;
    rest.extrapolation_start = first->extrapolation;  // the loop's one piece of state beyond the rig
    auto second = refine_rig(a, labels2, J, tr2, skin2, rest);
    ASSERT_TRUE(second) << second.message();
    EXPECT_FALSE(second->stopped_at_error);
    EXPECT_EQ(first->iterations + second->iterations, whole->iterations);
    std::vector<double> joined = first->squared_error;
    joined.insert(joined.end(), second->squared_error.begin() + 1, second->squared_error.end());
    EXPECT_EQ(joined, whole->squared_error);
    EXPECT_EQ(labels2, labels);
    EXPECT_EQ(skin2.bones, skin.bones);
    EXPECT_EQ(skin2.weights, skin.weights);
    ASSERT_EQ(tr2.size(), tr.size());
    EXPECT_EQ(std::memcmp(tr2.data(), tr.data(), tr.size() * sizeof(RigidTransform)), 0);
  }
}

// The bone-count search stops a count's refinement once it meets the tolerance and refines the
// chosen count on later: stopped and resumed, the refinement must end where one run through ends.
TEST(Skinning, RefinementStoppedAtAnErrorResumesExactly) {
  expect_stopped_refinement_resumes_exactly(
      [](const RefineOptions& ro, const RefineReport& whole) {
        EXPECT_GE(whole.iterations, 6) << "too short a refinement to stop inside";
        RefineOptions stopping = ro;
        stopping.stop_at_error = whole.squared_error[std::min<size_t>(3, whole.squared_error.size() - 1)];
        return stopping;
      },
      [](const RefineReport&, const RefineReport& first) {
        EXPECT_TRUE(first.stopped_at_error);
        EXPECT_LE(first.iterations, 3);
        EXPECT_TRUE(first.resumable);
      });
}

// Re-seeding starts after a refinement stopped at a looser gain (EncodeOptions::reseed_after_gain)
// and, when no round is kept, resumes it at the usual gain: stopped and resumed, the refinement
// must end where one run at the usual gain ends, and the stopped loop must say it can be resumed.
TEST(Skinning, RefinementStoppedAtALooserGainResumesExactly) {
  size_t k = 0;  // the iteration the looser gain stops at
  expect_stopped_refinement_resumes_exactly(
      [&](const RefineOptions& ro, const RefineReport& whole) {
        // A looser gain that the loop first falls under at iteration k, while the usual one goes on.
        const std::vector<double>& e = whole.squared_error;
        double looser = 0, smallest = 1;
        k = 0;
        for (size_t n = 1; n < e.size() && k == 0; ++n) {
          const double g = (e[n - 1] - e[n]) / e[n - 1];
          if (n >= 2 && g < smallest && g >= ro.min_relative_improvement && n + 1 < e.size()) k = n, looser = 0.5 * (g + smallest);
          smallest = std::min(smallest, g);
        }
        EXPECT_GT(k, 0u) << "no iteration to stop at inside the refinement";
        RefineOptions stopping = ro;
        stopping.min_relative_improvement = k > 0 ? looser : ro.min_relative_improvement;
        return stopping;
      },
      [&](const RefineReport&, const RefineReport& first) {
        EXPECT_EQ(size_t(first.iterations), k);
        EXPECT_TRUE(first.resumable);
      });
}

TEST(Skinning, ThoroughRefinementNeverIncreasesTheErrorWithinAPhase) {
  MeshAnimation a = bulging_tube();
  EncodeOptions o;
  o.bones = 3;
  o.thorough_refine = true;
  auto r = encode(a, o);
  ASSERT_TRUE(r) << r.message();
  expect_valid_skin(r->rig);
  expect_non_increasing(r->refine.unconstrained_error);
  expect_non_increasing(r->refine.squared_error);
  EXPECT_GT(r->refine.unconstrained_iterations, 0);
  EXPECT_LT(r->metrics.erms, r->paper_erms);
  expect_same_at_one_and_two_threads(a, o);
}

// The polish after the skeleton: the fit never gets worse, no vertex loses a bone, no two bones
// come to share a vertex that shared none (so the bone graph the tree came from keeps its edges),
// and the skeleton (tree, root, joints) is the one the unpolished rig gets. With polish_growth off
// no vertex gains a bone either.
TEST(Skinning, PolishKeepsTheSkeletonAndEveryBone) {
  MeshAnimation a = bulging_tube();
  EncodeOptions o;
  o.bones = 3;
  o.polish_iterations = 0;
  auto plain = encode(a, o);
  o.polish_iterations = EncodeOptions{}.polish_iterations;
  auto r = encode(a, o);
  o.polish_growth = false;
  auto fixed = encode(a, o);
  o.polish_growth = true;
  ASSERT_TRUE(plain && r && fixed);
  expect_valid_skin(r->rig);
  EXPECT_EQ(plain->polish.iterations, 0);
  EXPECT_GT(r->polish.iterations, 0);
  expect_non_increasing(r->polish.squared_error);
  EXPECT_LT(r->metrics.erms, plain->metrics.erms);
  EXPECT_LE(r->metrics.erms, fixed->metrics.erms);
  EXPECT_EQ(r->rig.parents, plain->rig.parents);
  EXPECT_EQ(r->rig.joints, plain->rig.joints);
  auto bones_of = [](const Rig& rig, size_t i) {
    std::set<uint16_t> b;
    for (size_t s = 0; s < 4; ++s)
      if (rig.skin_weights[4 * i + s] > 0) b.insert(rig.skin_bones[4 * i + s]);
    return b;
  };
  auto pairs_of = [&](const Rig& rig) {
    std::set<std::pair<uint16_t, uint16_t>> p;
    for (size_t i = 0; i < rig.vertex_count(); ++i)
      for (uint16_t x : bones_of(rig, i))
        for (uint16_t z : bones_of(rig, i)) p.insert({x, z});
    return p;
  };
  for (size_t i = 0; i < r->rig.vertex_count(); ++i) {
    const std::set<uint16_t> before = bones_of(plain->rig, i), after = bones_of(r->rig, i);
    EXPECT_TRUE(std::includes(after.begin(), after.end(), before.begin(), before.end())) << "vertex " << i << " lost a bone";
    EXPECT_EQ(bones_of(fixed->rig, i), before) << "vertex " << i;
  }
  const auto pairs_before = pairs_of(plain->rig), pairs_after = pairs_of(r->rig);
  EXPECT_TRUE(std::includes(pairs_before.begin(), pairs_before.end(), pairs_after.begin(), pairs_after.end()));
  // The progress callback reports it, and can stop it.
  o.polish_iterations = EncodeOptions{}.polish_iterations;
  int polish_calls = 0;
  auto stopped = encode(a, o, [&](std::string_view stage, double) { return stage != "polish" || ++polish_calls < 2; });
  ASSERT_FALSE(stopped);
  EXPECT_NE(stopped.message().find("polish cancelled"), std::string::npos) << stopped.message();
  EXPECT_EQ(polish_calls, 2);
  o.polish_iterations = -1;
  EXPECT_FALSE(encode(a, o));
}

// Support steps between full weight steps: the error still never rises, the skin keeps its
// constraints and locality, the fit is at least as close, and the result does not depend on the
// thread count.
TEST(Skinning, SupportStepsNeverIncreaseTheError) {
  MeshAnimation a = bulging_tube();
  EncodeOptions o;
  o.bones = 3;
  o.polish_iterations = 0;  // the refinements alone
  auto plain = encode(a, o);
  o.support_steps = 2;
  o.refine_iterations = 60;
  auto r = encode(a, o);
  ASSERT_TRUE(plain && r);
  expect_valid_skin(r->rig);
  expect_non_increasing(r->refine.squared_error);
  EXPECT_GT(r->refine.iterations, 3) << "support steps ran";
  EXPECT_LE(r->metrics.erms, plain->metrics.erms * (1 + 1e-9));
  EXPECT_NE(r->rig.encoder_settings.find("support_steps=2"), std::string::npos) << r->rig.encoder_settings;
  expect_same_at_one_and_two_threads(a, o);
  o.support_steps = -1;
  EXPECT_FALSE(encode(a, o));
}

// A start that spends two bones on the first segment of a four-segment tube and one bone on the
// middle two: refinement alone cannot move a bone across the mesh, re-seeding can. The tube is
// exactly rigid per segment, so four bones in the right places fit it to float precision.
// Segment 0 split between bones 0 and 1 (by ring), segments 1 and 2 on bone 2, 3 on bone 3.
static std::vector<uint32_t> misplaced_tube_labels(const MeshAnimation& a, const std::vector<int>& part) {
  std::vector<uint32_t> labels(a.triangle_count());
  for (size_t f = 0; f < labels.size(); ++f) {
    const int p = part[f] < 0 ? 1 : part[f];
    const bool first_half = a.rest[3 * a.triangles[3 * f]] < 0.5f;
    labels[f] = p == 0 ? (first_half ? 0u : 1u) : p == 3 ? 3u : 2u;
  }
  return labels;
}

// The squared error of the same refinement started from the tube's true segments.
static double error_from_true_segments(const MeshAnimation& a, const std::vector<int>& part, size_t J, const RefineOptions& ro) {
  std::vector<uint32_t> labels(a.triangle_count());
  for (size_t f = 0; f < labels.size(); ++f) labels[f] = uint32_t(part[f] < 0 ? 1 : part[f]);
  std::vector<RigidTransform> tr = fit_cluster_transforms(a, labels, J);
  SkinWeights skin = solve_skin_weights(a, labels, J, tr, ro.skinning);
  EXPECT_TRUE(refine_rig(a, labels, J, tr, skin, ro));
  return skinning_squared_error(a, skin, tr, J);
}

TEST(Skinning, ReseedingMovesARedundantBoneToTheWorstFittedPart) {
  std::vector<int> part;
  MeshAnimation a = test::jointed_tube(4, 12, &part);
  const size_t J = 4;
  std::vector<uint32_t> labels = misplaced_tube_labels(a, part);
  std::vector<RigidTransform> tr = fit_cluster_transforms(a, labels, J);
  RefineOptions ro;
  SkinWeights skin = solve_skin_weights(a, labels, J, tr, ro.skinning);
  ASSERT_TRUE(refine_rig(a, labels, J, tr, skin, ro));
  const double before = skinning_squared_error(a, skin, tr, J);
  ReseedOptions rs;
  rs.refine = ro;
  auto rep = reseed_bones(a, labels, J, tr, skin, rs);
  ASSERT_TRUE(rep) << rep.message();
  const double after = skinning_squared_error(a, skin, tr, J);
  const double from_truth = error_from_true_segments(a, part, J, ro);  // for scale
  std::printf("reseeding the tube: squared error %.4g -> %.4g (%.4g from the true segments), %d of %d rounds kept\n", before,
              after, from_truth, rep->rounds_kept, rep->rounds_tried);
  EXPECT_GE(rep->rounds_kept, 1);
  EXPECT_LT(after, 1e-2 * before);
  EXPECT_LT(after, 2 * from_truth + 1e-9);
  EXPECT_DOUBLE_EQ(rep->squared_error.back(), after);
  for (size_t n = 1; n < rep->squared_error.size(); ++n) EXPECT_LT(rep->squared_error[n], rep->squared_error[n - 1]);
  for (size_t i = 0; i < a.vertex_count(); ++i) {
    double sum = 0;
    for (int s = 0; s < 4; ++s) {
      sum += skin.weights[4 * i + size_t(s)];
      EXPECT_GE(skin.weights[4 * i + size_t(s)], 0.0);
    }
    EXPECT_NEAR(sum, 1.0, 1e-6);
  }
}

// The same start, one round: the retired redundant bone (one of the two on segment 0) restarts on
// a half of the worst-fitted bone's region, and the clustering's split of bone 2's triangles cuts
// them where segments 1 and 2 meet. So after the one round the restarted bone holds one whole
// segment, and the rig fits closer than when the bone starts on the patch around the worst vertex
// (split_worst_bone = false), a few rings of one segment.
TEST(Skinning, ReseedingSplitsTheWorstFittedBoneWhereItsPartsMeet) {
  std::vector<int> part;
  MeshAnimation a = test::jointed_tube(4, 12, &part);
  const size_t T = a.triangle_count(), J = 4;
  std::vector<uint32_t> start = misplaced_tube_labels(a, part);
  RefineOptions ro;
  std::vector<RigidTransform> start_tr = fit_cluster_transforms(a, start, J);
  SkinWeights start_skin = solve_skin_weights(a, start, J, start_tr, ro.skinning);
  ASSERT_TRUE(refine_rig(a, start, J, start_tr, start_skin, ro));
  const double from_truth = error_from_true_segments(a, part, J, ro);
  const double before = skinning_squared_error(a, start_skin, start_tr, J);
  double after[2] = {0, 0};
  for (bool split : {true, false}) {
    std::vector<uint32_t> labels = start;
    std::vector<RigidTransform> tr = start_tr;
    SkinWeights skin = start_skin;
    ReseedOptions rs;
    rs.refine = ro;
    rs.max_rounds = 1;
    rs.split_worst_bone = split;
    auto rep = reseed_bones(a, labels, J, tr, skin, rs);
    ASSERT_TRUE(rep) << rep.message();
    after[split ? 0 : 1] = skinning_squared_error(a, skin, tr, J);
    if (!split) continue;
    ASSERT_EQ(rep->rounds_kept, 1);
    ASSERT_EQ(rep->restarted.size(), 1u);
    const uint32_t j = rep->restarted[0];
    EXPECT_TRUE(j == 0 || j == 1) << "a bone of segment 0 is the redundant one";
    // The restarted bone's triangles: most of segment 1 or of segment 2, and nothing of the others.
    size_t on[4] = {0, 0, 0, 0}, of[4] = {0, 0, 0, 0};
    for (size_t f = 0; f < T; ++f) {
      if (part[f] < 0) continue;
      ++of[part[f]];
      if (labels[f] == j) ++on[part[f]];
    }
    const int segment = on[1] > on[2] ? 1 : 2;
    EXPECT_GE(double(on[segment]), 0.9 * double(of[segment]));
    for (int p = 0; p < 4; ++p) {
      if (p == segment) continue;
      EXPECT_LE(double(on[p]), 0.1 * double(of[p])) << "segment " << p;
    }
  }
  std::printf("one round on the tube: squared error %.4g -> %.4g with the split, %.4g with the patch (%.4g from the true segments)\n",
              before, after[0], after[1], from_truth);
  EXPECT_LT(after[0], 0.05 * before);
  EXPECT_LT(after[0], after[1]);
}

// ReseedOptions::finish = false leaves the full refinement to the caller (the encoder runs one
// after its last stage that restarts bones): the rounds then end where the kept trial did, and
// that one refinement gives the rig the rounds would have finished themselves, bit for bit.
TEST(Skinning, ReseedingLeftUnfinishedEndsAsTheFinishedRoundsDo) {
  std::vector<int> part;
  MeshAnimation a = test::jointed_tube(4, 12, &part);
  const size_t J = 4;
  std::vector<uint32_t> start = misplaced_tube_labels(a, part);
  RefineOptions ro;
  std::vector<RigidTransform> start_tr = fit_cluster_transforms(a, start, J);
  SkinWeights start_skin = solve_skin_weights(a, start, J, start_tr, ro.skinning);
  ASSERT_TRUE(refine_rig(a, start, J, start_tr, start_skin, ro));
  ReseedOptions rs;
  rs.refine = ro;
  std::vector<uint32_t> labels = start;
  std::vector<RigidTransform> tr = start_tr;
  SkinWeights skin = start_skin;
  auto finished = reseed_bones(a, labels, J, tr, skin, rs);
  rs.finish = false;
  std::vector<uint32_t> labels2 = start;
  std::vector<RigidTransform> tr2 = start_tr;
  SkinWeights skin2 = start_skin;
  auto unfinished = reseed_bones(a, labels2, J, tr2, skin2, rs);
  ASSERT_TRUE(finished && unfinished);
  ASSERT_GE(unfinished->rounds_kept, 1);
  EXPECT_TRUE(finished->finished);
  EXPECT_FALSE(unfinished->finished);
  EXPECT_EQ(unfinished->rounds_kept, finished->rounds_kept);
  EXPECT_EQ(unfinished->squared_error.back(), skinning_squared_error(a, skin2, tr2, J));
  ASSERT_TRUE(refine_rig(a, labels2, J, tr2, skin2, ro));
  EXPECT_EQ(skinning_squared_error(a, skin2, tr2, J), finished->squared_error.back());
  EXPECT_EQ(skin2.weights, skin.weights);
  EXPECT_EQ(skin2.bones, skin.bones);
}

// A bone that no vertex carries (the refinement can starve one) costs nothing to retire, so the
// first round restarts it, before any redundant pair. Here bone 3 holds one triangle of segment 0
// and no weight, and bone 2 spans segments 2 and 3.
TEST(Skinning, ReseedingRestartsAnIdleBoneFirst) {
  std::vector<int> part;
  MeshAnimation a = test::jointed_tube(4, 12, &part);
  const size_t T = a.triangle_count(), J = 4;
  std::vector<uint32_t> labels(T);
  for (size_t f = 0; f < T; ++f) labels[f] = part[f] <= 0 ? 0u : part[f] == 1 ? 1u : 2u;
  const size_t lone = size_t(std::find(part.begin(), part.end(), 0) - part.begin());
  ASSERT_LT(lone, T);
  labels[lone] = 3;
  std::vector<RigidTransform> tr = fit_cluster_transforms(a, labels, J);
  RefineOptions ro;
  SkinWeights skin = solve_skin_weights(a, labels, J, tr, ro.skinning);
  for (size_t i = 0; i < a.vertex_count(); ++i) {  // bone 3's weight to bone 0, which moves the same
    double moved = 0;
    for (int s = 0; s < 4; ++s)
      if (skin.bones[4 * i + size_t(s)] == 3) moved += skin.weights[4 * i + size_t(s)], skin.weights[4 * i + size_t(s)] = 0;
    if (moved == 0) continue;
    int slot = -1;
    for (int s = 0; s < 4; ++s)
      if (skin.weights[4 * i + size_t(s)] > 0 && skin.bones[4 * i + size_t(s)] == 0) slot = s;
    for (int s = 0; s < 4 && slot < 0; ++s)
      if (skin.weights[4 * i + size_t(s)] == 0) slot = s, skin.bones[4 * i + size_t(s)] = 0;
    ASSERT_GE(slot, 0);
    skin.weights[4 * i + size_t(slot)] += moved;
  }
  auto carried = [&](uint32_t j) {
    for (size_t x = 0; x < skin.weights.size(); ++x)
      if (skin.weights[x] > 0 && skin.bones[x] == j) return true;
    return false;
  };
  ASSERT_FALSE(carried(3));
  const double before = skinning_squared_error(a, skin, tr, J);
  ReseedOptions rs;
  rs.max_rounds = 1;
  rs.refine = ro;
  auto rep = reseed_bones(a, labels, J, tr, skin, rs);
  ASSERT_TRUE(rep) << rep.message();
  const double after = skinning_squared_error(a, skin, tr, J);
  std::printf("re-seeding an idle bone: squared error %.4g -> %.4g\n", before, after);
  ASSERT_EQ(rep->rounds_kept, 1);
  EXPECT_EQ(rep->restarted, std::vector<uint32_t>{3});
  EXPECT_TRUE(carried(3));
  EXPECT_LT(after, 0.5 * before);
}

// Idle means less weight than one vertex carries (here, where a tenth of an average bone's share
// is less: V / J = 8 / 5), and the lightest comes first.
TEST(Skinning, IdleBonesCarryLessThanAVertexLightestFirst) {
  SkinWeights skin;
  // Vertices 0-4 on bone 0; vertex 5 shares bone 0 with bone 3 (0.6) and bone 1 (0.3); bone 2 has
  // nothing; bone 4 carries exactly one vertex's weight over two vertices.
  skin.bones = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 3, 1, 0, 4, 0, 0, 0, 4, 0, 0, 0};
  skin.weights = {1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 0.1, 0.6, 0.3, 0, 0.5, 0, 0, 0, 0.5, 0, 0, 0};
  EXPECT_EQ(idle_bones(skin, 5), (std::vector<uint32_t>{2, 1, 3}));
}

// ... or less than a tenth of an average bone's share where that is more: 100 vertices over 2
// bones give a bound of 5 vertices' weight, and 3 full vertices are under it.
TEST(Skinning, IdleBonesCarryLessThanATenthOfAnAverageShare) {
  SkinWeights skin;
  skin.bones.assign(400, 0);
  skin.weights.assign(400, 0.0);
  for (size_t i = 0; i < 100; ++i) skin.weights[4 * i] = 1, skin.bones[4 * i] = i < 3 ? 1 : 0;
  EXPECT_EQ(idle_bones(skin, 2), (std::vector<uint32_t>{1}));
  for (size_t i = 3; i < 6; ++i) skin.bones[4 * i] = 1;  // 6 vertices: over the bound
  EXPECT_TRUE(idle_bones(skin, 2).empty());
}

// A rig that already reproduces its input gets no round, and is exactly the rig without
// re-seeding.
TEST(Skinning, ReseedingLeavesAnExactRigAlone) {
  MeshAnimation a = test::jointed_tube(3, 10);
  EncodeOptions o;
  o.bones = 3;
  o.reseed_rounds = 0;
  auto plain = encode(a, o);
  o.reseed_rounds = 2;
  auto reseeded = encode(a, o);
  ASSERT_TRUE(plain && reseeded);
  ASSERT_TRUE(reseeded->reseed);
  EXPECT_EQ(reseeded->reseed->rounds_tried, 0);
  EXPECT_LT(reseeded->metrics.erms, kNegligibleErms);
  EXPECT_FALSE(plain->reseed);
  EXPECT_EQ(plain->rig.skin_weights, reseeded->rig.skin_weights);
  EXPECT_EQ(plain->rig.rotations, reseeded->rig.rotations);
}

// The progress callback can stop re-seeding, inside a round's refinement too.
TEST(Skinning, ReseedingCanBeCancelled) {
  MeshAnimation a = bulging_tube();
  EncodeOptions o;
  o.bones = 3;
  o.reseed_rounds = 2;
  int reseed_calls = 0;
  auto r = encode(a, o, [&](std::string_view stage, double) { return stage != "reseed" || ++reseed_calls < 3; });
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("cancelled"), std::string::npos) << r.message();
  EXPECT_EQ(reseed_calls, 3);
}

// A bone count whose pair tables would not fit is an error that says how many bones would, before
// any work (horse-gallop at 16,843 bones was killed by the system after 24 GB: 38.6 GB needed);
// one that fits encodes. jointed_tube(4, 8) has 480 triangles.
TEST(Skinning, BoneCountsWhosePairTablesDoNotFitAreRefused) {
  MeshAnimation a = test::jointed_tube(4, 8);
  a.name = "tube";
  EncodeOptions o;
  o.bones = 100;
  o.memory_limit_bytes = 1'000'000;  // 100 bones need 100² x 136 = 1.36 MB
  int calls = 0;
  auto r = encode(a, o, [&](std::string_view, double) { return ++calls, true; });
  ASSERT_FALSE(r);
  EXPECT_EQ(calls, 0) << "refused before the clustering";
  EXPECT_EQ(r.message().rfind("tube: 100 bones need about 1 MB for", 0), 0u) << r.message();
  EXPECT_NE(r.message().find("more than the 1 MB available"), std::string::npos) << r.message();
  EXPECT_NE(r.message().find("at most 85 bones fit"), std::string::npos) << r.message();  // ⌊√(1e6 / 136)⌋
  o.bones = 85;
  auto fits = encode(a, o);
  ASSERT_TRUE(fits) << fits.message();
  EXPECT_EQ(fits->rig.parents.size(), 85u);
  // Without a limit of its own the encoder takes the memory available now, which these do not approach.
  o.memory_limit_bytes = 0;
  EXPECT_TRUE(encode(a, o));
}

// The memory the check allows: MemAvailable, lowered to the headroom of every control group the
// process is in and their ancestors (v1 and v2), "max" and v1's "no limit" left out.
TEST(AvailableMemory, IsTheLeastOfMemAvailableAndEveryGroupsHeadroom) {
  using encoder::detail::available_memory_bytes;
  test::ScratchDir dir;
  const std::string root = dir.path.string();
  auto put = [&](const std::string& rel, const std::string& text) {
    std::filesystem::create_directories(std::filesystem::path(root + rel).parent_path());
    test::write_text(root + rel, text);
  };
  const std::string meminfo = "MemTotal: 8000000 kB\nMemFree: 100 kB\nMemAvailable: 4000000 kB\n";
  EXPECT_EQ(available_memory_bytes(meminfo, "", root), 4000000ull * 1024);
  EXPECT_EQ(available_memory_bytes("", "", root), 0u) << "nothing known";
  // v2: the group's own limit, then a tighter one on its parent.
  put("/ci/job/memory.max", "3000000000\n");
  put("/ci/job/memory.current", "1000000000\n");
  EXPECT_EQ(available_memory_bytes(meminfo, "0::/ci/job\n", root), 2000000000u);
  put("/ci/memory.max", "1500000000\n");
  put("/ci/memory.current", "1200000000\n");
  EXPECT_EQ(available_memory_bytes(meminfo, "0::/ci/job\n", root), 300000000u);
  put("/ci/memory.max", "max\n");
  EXPECT_EQ(available_memory_bytes(meminfo, "0::/ci/job\n", root), 2000000000u);
  // v1: the memory controller's line only, and its "no limit" (about 2^63) ignored.
  put("/memory/box/memory.limit_in_bytes", "9223372036854771712\n");
  put("/memory/box/memory.usage_in_bytes", "5\n");
  EXPECT_EQ(available_memory_bytes(meminfo, "4:memory:/box\n3:cpuset:/ci/job\n", root), 4000000ull * 1024);
  put("/memory/box/memory.limit_in_bytes", "1000\n");
  put("/memory/box/memory.usage_in_bytes", "4000\n");
  EXPECT_EQ(available_memory_bytes(meminfo, "4:memory:/box\n", root), 1u) << "over its limit: full, yet known";
  std::filesystem::remove(root + "/memory/box/memory.usage_in_bytes");
  EXPECT_EQ(available_memory_bytes(meminfo, "4:memory:/box\n", root), 1000u) << "no usage to read: the limit";
}

TEST(Skinning, DeterministicAtAnyThreadCount) {
  MeshAnimation a = test::jointed_tube(4, 8);
  EncodeOptions o;
  o.bones = 4;
  expect_same_at_one_and_two_threads(a, o);
}

// On a real dataset, the stored file is the same bytes at 1, 2, 3 and 5 threads: threads take
// ranges of frames and vertices whose bounds move with the count, so the sums must not.
TEST(SkinningData, AnyThreadCountWritesTheSameFile) {
  OSSIFY_REQUIRE_DATA(dir, "horse-gallop", true);
  auto a = load_mesh_animation(dir);
  ASSERT_TRUE(a) << a.message();
  std::vector<uint8_t> first;
  for (int threads : {1, 2, 3, 5}) {
    EncodeOptions o;
    o.bones = 10;
    o.threads = threads;
    auto r = encode(*a, o);
    ASSERT_TRUE(r) << r.message();
    auto file = encode_rig_file_smallest_within_budget(r->rig, *a, 0.02);
    ASSERT_TRUE(file) << file.message();
    if (first.empty())
      first = file->bytes;
    else
      EXPECT_EQ(file->bytes, first) << threads << " threads";
  }
}

// Encodes from several threads at once: one of them has the encoder's persistent workers, the
// others find them busy and run their loops on threads of their own; every rig is the one a
// lone encode makes, at 2 and at 3 threads per encode.
TEST(Skinning, ConcurrentEncodesMakeTheSameRig) {
  const MeshAnimation a = test::jointed_tube(4, 8);
  for (int threads : {2, 3}) {
    EncodeOptions o;
    o.bones = 4;
    o.threads = threads;
    const auto alone = encode(a, o);
    ASSERT_TRUE(alone) << alone.message();
    std::vector<Result<EncodeResult>> results;
    for (int n = 0; n < 3; ++n) results.emplace_back(Error{"not run"});
    std::vector<std::thread> callers;
    for (int n = 0; n < 3; ++n) callers.emplace_back([&, n] { results[size_t(n)] = encode(a, o); });
    for (auto& t : callers) t.join();
    for (const auto& r : results) {
      ASSERT_TRUE(r) << r.message();
      EXPECT_EQ(r->rig.skin_bones, alone->rig.skin_bones);
      EXPECT_EQ(r->rig.skin_weights, alone->rig.skin_weights);
      EXPECT_EQ(r->rig.rotations, alone->rig.rotations);
      EXPECT_EQ(r->rig.translations, alone->rig.translations);
    }
  }
}

// The weight solver's own small LDLT against Eigen's, bit for bit, on the systems it meets:
// well and badly conditioned, singular (bones that move alike), zero, indefinite, and right-hand
// sides with zeros (which Eigen's forward sweep skips).
TEST(SmallLdlt, SolvesAsEigenDoesBitForBit) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  using Small = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 32, 32>;
  using SmallVec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 32, 1>;
  size_t checked = 0;
  for (size_t m = 1; m <= 3; ++m)
    for (int kind = 0; kind < 6; ++kind)
      for (int trial = 0; trial < 200; ++trial) {
        Eigen::MatrixXd B(m, m);
        for (Eigen::Index x = 0; x < B.size(); ++x) B.data()[x] = u(rng);
        Small K = B * B.transpose();
        const double scale = std::pow(10.0, 12 * u(rng));
        if (kind == 1) K.col(0) = K.col(m - 1), K.row(0) = K.row(m - 1);  // two equal unknowns
        if (kind == 2) K.setZero();
        if (kind == 3) K -= 0.5 * Small::Identity(Eigen::Index(m), Eigen::Index(m));  // indefinite
        if (kind == 4) K.diagonal() *= 1e-9;
        K *= scale;
        SmallVec b(m);
        for (size_t x = 0; x < m; ++x) b(Eigen::Index(x)) = kind == 5 && x % 2 == 0 ? 0.0 : u(rng) * scale;
        double k[3][3] = {}, y[3] = {};
        for (size_t r = 0; r < m; ++r)
          for (size_t c = 0; c <= r; ++c) k[r][c] = K(Eigen::Index(r), Eigen::Index(c));
        detail::ldlt_solve_upto3(k, b.data(), m, y);
        const SmallVec expected = K.ldlt().solve(b);
        ASSERT_EQ(std::memcmp(y, expected.data(), m * sizeof(double)), 0)
            << "m " << m << " kind " << kind << " trial " << trial << ": " << y[0] << " vs " << expected(0);
        ++checked;
      }
  EXPECT_EQ(checked, 3u * 6u * 200u);
}

// V random rest positions and F frames of random positions in [-3, 3]³ (one triangle, which the
// bit-for-bit tests below do not read), and a skin of 1 + i % 4 influences on vertex i over J
// bones, weights positive and summing to 1.
MeshAnimation random_animation(std::mt19937& rng, size_t V, size_t F) {
  std::uniform_real_distribution<double> u(-3, 3);
  MeshAnimation a;
  a.rest = std::vector<float>(3 * V);
  a.frames = std::vector<float>(3 * V * F);
  for (float& x : a.rest) x = float(u(rng));
  for (float& x : a.frames) x = float(u(rng));
  a.triangles = {0, 1, 2};
  return a;
}

// `count` transforms with uniformly random unit quaternions and translations in [-1, 1]³.
std::vector<RigidTransform> random_transforms(std::mt19937& rng, size_t count) {
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<RigidTransform> tr(count);
  for (RigidTransform& t : tr) {
    Eigen::Quaterniond q(u(rng), u(rng), u(rng), u(rng));
    q.normalize();
    t.quat = {q.w(), q.x(), q.y(), q.z()};
    t.translation = {u(rng), u(rng), u(rng)};
  }
  return tr;
}

// The row-major rotation of t's unit quaternion, written out here so that the bit-for-bit tests
// do not take it from the code they check.
void rotation_of(const RigidTransform& t, double R[9]) {
  const double w = t.quat[0], x = t.quat[1], y = t.quat[2], z = t.quat[3];
  R[0] = w * w + x * x - y * y - z * z, R[1] = 2 * (x * y - w * z), R[2] = 2 * (x * z + w * y);
  R[3] = 2 * (x * y + w * z), R[4] = w * w - x * x + y * y - z * z, R[5] = 2 * (y * z - w * x);
  R[6] = 2 * (x * z - w * y), R[7] = 2 * (y * z + w * x), R[8] = w * w - x * x - y * y + z * z;
}

SkinWeights random_skin(std::mt19937& rng, size_t V, size_t J) {
  std::uniform_real_distribution<double> u(0.2, 1.2);
  SkinWeights skin;
  skin.bones.assign(4 * V, 0);
  skin.weights.assign(4 * V, 0.0);
  for (size_t i = 0; i < V; ++i) {
    const int n = 1 + int(i % 4);
    double sum = 0;
    for (int s = 0; s < n; ++s) skin.bones[4 * i + size_t(s)] = uint16_t((i + size_t(s)) % J), sum += skin.weights[4 * i + size_t(s)] = u(rng);
    for (int s = 0; s < n; ++s) skin.weights[4 * i + size_t(s)] /= sum;
  }
  return skin;
}

// The refinement's error, whichever loop evaluates it (four frames per register where the CPU
// has AVX2, the last frames one by one), is the definition summed in its order, bit for bit:
// frame by frame over the vertices in index order, then over the frames.
TEST(SkinningError, IsTheDefinitionBitForBitAtAnyFrameCount) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int frames : {1, 3, 4, 7, 9}) {
    // Frames close to what the rig makes of the rest positions (set below): the residuals are
    // then small against the positions, so a change in the last bits of any sum shows in the total.
    const size_t V = 61, F = size_t(frames), J = 5;
    MeshAnimation a = random_animation(rng, V, F);
    const SkinWeights skin = random_skin(rng, V, J);
    const std::vector<RigidTransform> tr = random_transforms(rng, F * J);
    double expected = 0;
    for (int pass = 0; pass < 2; ++pass)  // the rig's positions, then the error against them
    for (size_t k = 0; k < F; ++k) {
      double frame = 0;
      for (size_t i = 0; i < V; ++i) {
        double p[3] = {0, 0, 0};
        for (int s = 0; s < 4; ++s) {
          const double w = skin.weights[4 * i + size_t(s)];
          if (w == 0) continue;
          const RigidTransform& t = tr[k * J + skin.bones[4 * i + size_t(s)]];
          double R[9];
          rotation_of(t, R);
          for (int c = 0; c < 3; ++c)
            p[c] += w * (R[3 * c] * double(a.rest[3 * i]) + R[3 * c + 1] * double(a.rest[3 * i + 1]) +
                         R[3 * c + 2] * double(a.rest[3 * i + 2]) + t.translation[size_t(c)]);
        }
        for (int c = 0; c < 3; ++c) {
          if (pass == 0) {
            a.frame(k)[3 * i + size_t(c)] = float(p[c] + 1e-5 * u(rng));
            continue;
          }
          const double d = p[c] - double(a.frame(k)[3 * i + size_t(c)]);
          frame += d * d;
        }
      }
      if (pass == 1) expected += frame;
    }
    for (int threads : {1, 2}) {
      const double got = skinning_squared_error(a, skin, tr, J, threads);
      EXPECT_EQ(std::memcmp(&got, &expected, sizeof(double)), 0) << frames << " frames, " << threads << " threads: " << got << " vs " << expected;
    }
  }
}

// The transform step's frame sums, whichever loop adds them (four frames per register where the
// CPU has AVX2, the frames past the last four one by one), are the plain sums in vertex order,
// bit for bit, on 1 and 2 threads.
TEST(FrameBoneSums, AreThePlainSumsBitForBitAtAnyFrameCount) {
  std::mt19937 rng(5);
  for (int frames : {1, 3, 4, 6, 9}) {
    const size_t V = 53, F = size_t(frames), J = 6;
    const MeshAnimation a = random_animation(rng, V, F);
    const SkinWeights skin = random_skin(rng, V, J);
    std::vector<double> expected(F * J * 12, 0.0);
    for (size_t k = 0; k < F; ++k)
      for (size_t i = 0; i < V; ++i)
        for (int s = 0; s < 4; ++s) {
          const double w = skin.weights[4 * i + size_t(s)];
          if (w <= 0) continue;
          double* d = &expected[(k * J + skin.bones[4 * i + size_t(s)]) * 12];
          const double v[4] = {a.rest[3 * i], a.rest[3 * i + 1], a.rest[3 * i + 2], 1.0};
          for (int c = 0; c < 3; ++c)
            for (int x = 0; x < 4; ++x) d[4 * c + x] += w * double(a.frame(k)[3 * i + size_t(c)]) * v[x];
        }
    for (int threads : {1, 2}) {
      const std::vector<double> got = detail::frame_bone_sums(a, skin, J, threads);
      ASSERT_EQ(got.size(), expected.size());
      EXPECT_EQ(std::memcmp(got.data(), expected.data(), got.size() * sizeof(double)), 0) << frames << " frames, " << threads << " threads";
    }
  }
}

// The support refit's normal equations, whichever loop builds them (four frames per register
// where the CPU has AVX2, the frames past the last four one by one), are the plain frame-by-frame
// sums bit for bit, for 1 to 4 bones.
TEST(SupportGram, IsThePlainSumBitForBitAtAnyFrameCount) {
  std::mt19937 rng(3);
  for (int frames : {1, 3, 4, 6, 9}) {
    const size_t V = 17, F = size_t(frames), J = 5;
    const MeshAnimation a = random_animation(rng, V, F);
    const std::vector<RigidTransform> tr = random_transforms(rng, F * J);
    const detail::FrameTransforms fr = detail::frame_transforms(tr, J, F);
    for (size_t i = 0; i < V; ++i)
      for (int n = 1; n <= 4; ++n) {
        const uint16_t bones[4] = {uint16_t(i % J), uint16_t((i + 2) % J), uint16_t((i + 3) % J), uint16_t((i + 4) % J)};
        double G[16], h[4], eG[16] = {}, eh[4] = {};
        detail::support_gram(a, fr, tr, i, bones, n, G, h);
        for (size_t k = 0; k < F; ++k) {
          double y[4][3];
          for (int s = 0; s < n; ++s) {
            const RigidTransform& t = tr[k * J + bones[s]];
            double R[9];
            rotation_of(t, R);
            for (int c = 0; c < 3; ++c)
              y[s][c] = R[3 * c] * double(a.rest[3 * i]) + R[3 * c + 1] * double(a.rest[3 * i + 1]) +
                        R[3 * c + 2] * double(a.rest[3 * i + 2]) + t.translation[size_t(c)];
          }
          const float* f = &a.frame(k)[3 * i];
          for (int x = 0; x < n; ++x) {
            for (int z = x; z < n; ++z) eG[4 * x + z] += y[x][0] * y[z][0] + y[x][1] * y[z][1] + y[x][2] * y[z][2];
            eh[x] += y[x][0] * double(f[0]) + y[x][1] * double(f[1]) + y[x][2] * double(f[2]);
          }
        }
        for (int x = 0; x < n; ++x) {
          for (int z = x; z < n; ++z) ASSERT_EQ(std::memcmp(&G[4 * x + z], &eG[4 * x + z], sizeof(double)), 0) << frames << " frames, vertex " << i << ", G " << x << z;
          ASSERT_EQ(std::memcmp(&h[x], &eh[x], sizeof(double)), 0) << frames << " frames, vertex " << i << ", h " << x;
        }
      }
  }
}

// The weight solver's H = P Q, whichever vector loop this CPU runs, against a plain triple loop,
// at row counts around its 4-row blocks and column counts around its 8- and 16-column blocks.
TEST(RowProduct, MatchesAPlainProductAtEveryBlockEdge) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  for (size_t rows : {1u, 3u, 4u, 5u, 8u, 9u})
    for (size_t cols : {8u, 16u, 24u, 32u, 40u})
      for (size_t depth : {1u, 12u, 577u}) {
        std::vector<double> P(rows * depth), Q(depth * cols), H(rows * cols, -7);
        for (double& x : P) x = u(rng);
        for (double& x : Q) x = u(rng);
        detail::row_product(P.data(), rows, depth, Q.data(), cols, H.data());
        for (size_t r = 0; r < rows; ++r)
          for (size_t c = 0; c < cols; ++c) {
            double want = 0;
            for (size_t d = 0; d < depth; ++d) want += P[r * depth + d] * Q[d * cols + c];
            ASSERT_NEAR(H[r * cols + c], want, 1e-12 * double(depth)) << rows << "x" << depth << "x" << cols << " at " << r << "," << c;
          }
      }
}

TEST(Skeleton, ChainOfHingesIsRecovered) {
  MeshAnimation a = test::jointed_tube(3, 10);
  EncodeOptions o;
  o.bones = 3;
  auto r = encode(a, o);
  ASSERT_TRUE(r) << r.message();
  const Rig& rig = r->rig;
  // A chain: as an undirected tree, a path (no bone with more than two neighbours).
  ASSERT_EQ(rig.parents.size(), 3u);
  EXPECT_EQ(std::count(rig.parents.begin(), rig.parents.end(), -1), 1);
  std::vector<int> degree(3, 0);
  for (size_t j = 0; j < 3; ++j)
    if (rig.parents[j] >= 0) ++degree[j], ++degree[size_t(rig.parents[j])];
  EXPECT_EQ(*std::max_element(degree.begin(), degree.end()), 2) << "not a chain";
  // Every non-root joint lies on a true hinge axis (x = 1 or 2, y = 0; any z along the axis),
  // and the regularisation keeps it from flying along the axis.
  const double diag = bounding_box_diagonal(a.rest);
  for (size_t j = 0; j < 3; ++j) {
    if (rig.parents[j] < 0) continue;
    const float* q = &rig.joints[3 * j];
    const double hx = std::round(q[0]);
    EXPECT_TRUE(hx == 1.0 || hx == 2.0) << q[0];
    EXPECT_LT(std::hypot(q[0] - hx, double(q[1])), 1e-3 * diag) << "joint " << j;
    EXPECT_LT(std::fabs(q[2]), 0.15) << "joint " << j << " flies along its hinge axis";
  }
}

// The largest change over the frames of any bone's local translation (parent-relative, at the
// joint), over the rest diagonal: 0 when every joint stays attached (fixed bone lengths).
double local_translation_drift(const Rig& rig) {
  const size_t J = rig.bone_count(), F = rig.frame_count();
  std::vector<float> l_rot(4 * J), l_trans(3 * J), first(3 * J);
  double worst = 0;
  for (size_t k = 0; k < F; ++k) {
    global_to_local<float>(rig.parents, rig.joints, std::span(&rig.rotations[4 * k * J], 4 * J),
                           std::span(&rig.translations[3 * k * J], 3 * J), l_rot, l_trans);
    if (k == 0) first = l_trans;
    for (size_t j = 0; j < J; ++j) {
      if (rig.parents[j] < 0) continue;
      double d2 = 0;
      for (int c = 0; c < 3; ++c) d2 += std::pow(double(l_trans[3 * j + size_t(c)]) - first[3 * j + size_t(c)], 2);
      worst = std::max(worst, std::sqrt(d2));
    }
  }
  return worst / bounding_box_diagonal(rig.rest_positions);
}

TEST(JointAttachment, ExactHingedTubeStaysExactWithFixedBoneLengths) {
  MeshAnimation a = test::jointed_tube(3, 10);
  EncodeOptions o;
  o.bones = 3;
  o.polish_iterations = 0;  // the refined rig that attaching starts from: attaching never polishes
  auto free = encode(a, o);
  o.polish_iterations = EncodeOptions{}.polish_iterations;
  o.attach_joints = true;
  auto attached = encode(a, o);
  ASSERT_TRUE(free && attached);
  ASSERT_TRUE(attached->joint_refit.has_value());
  std::printf("hinged tube: erms %.3g free, %.3g attached; local translations drift %.2g of the diagonal "
              "(%.2g free)\n",
              free->metrics.erms, attached->metrics.erms, local_translation_drift(attached->rig),
              local_translation_drift(free->rig));
  // A rigid articulated motion meets the constraint already: attaching keeps the fit near exact
  // (erms is in thousandths of the diagonal; measured 0.0029 free, 0.0053 attached).
  EXPECT_LT(attached->metrics.erms, 0.01);
  EXPECT_LT(local_translation_drift(attached->rig), 1e-6);
  EXPECT_NEAR(attached->free_erms, free->metrics.erms, 1e-4);  // double transforms against the float rig
  const auto& trace = attached->joint_refit->squared_error;
  for (size_t n = 1; n < trace.size(); ++n) EXPECT_LE(trace[n], trace[n - 1]) << "iteration " << n;
}

TEST(JointAttachment, RejectsASkeletonOutOfOrder) {
  MeshAnimation a = test::jointed_tube(2, 4);
  std::vector<uint32_t> labels(a.triangle_count(), 0);
  for (size_t t = labels.size() / 2; t < labels.size(); ++t) labels[t] = 1;
  auto tr = fit_cluster_transforms(a, labels, 2);
  SkinningOptions so;
  SkinWeights skin = solve_skin_weights(a, labels, 2, tr, so);
  AttachedJoints child_first{{1, -1}, {1, 0, 0, 1, 0, 0}, {0, 1}};
  auto r = attach_joints(a, labels, 2, child_first, tr, skin, so);
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("before its parent"), std::string::npos) << r.message();
  AttachedJoints two_roots{{-1, -1}, {1, 0, 0, 1, 0, 0}, {0, 1}};
  r = attach_joints(a, labels, 2, two_roots, tr, skin, so);
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("one root"), std::string::npos) << r.message();
  AttachedJoints short_joints{{-1, 0}, {1, 0, 0}, {0, 1}};
  EXPECT_FALSE(attach_joints(a, labels, 2, short_joints, tr, skin, so));
  AttachedJoints fine{{-1, 0}, {1, 0, 0, 1, 0, 0}, {0, 1}};
  ASSERT_TRUE(attach_joints(a, labels, 2, fine, tr, skin, so));
  EXPECT_LT(joint_detachment(fine, tr, 2), 1e-9);
}

TEST(Skeleton, StarOfFourLimbsIsRecovered) {
  std::vector<float> pivots;
  MeshAnimation a = test::star_sheet(16, &pivots);
  EncodeOptions o;
  o.bones = 5;
  auto r = encode(a, o);
  ASSERT_TRUE(r) << r.message();
  const Rig& rig = r->rig;
  ASSERT_EQ(rig.bone_count(), 5u);
  // A star: one bone joined to the four others, and that bone (the body, nearest the centre of
  // mass) is the root.
  std::vector<int> degree(5, 0);
  for (size_t j = 0; j < 5; ++j)
    if (rig.parents[j] >= 0) ++degree[j], ++degree[size_t(rig.parents[j])];
  const size_t hub = size_t(std::max_element(degree.begin(), degree.end()) - degree.begin());
  EXPECT_EQ(degree[hub], 4) << "not a star";
  EXPECT_EQ(rig.parents[hub], -1) << "the body is not the root";
  // Every limb's joint is at its ball joint, each true joint taken once.
  const double diag = bounding_box_diagonal(a.rest);
  std::vector<char> taken(4, 0);
  for (size_t j = 0; j < 5; ++j) {
    if (rig.parents[j] < 0) continue;
    size_t best = 0;
    double dist = 1e30;
    for (size_t p = 0; p < 4; ++p) {
      const double d = std::hypot(rig.joints[3 * j] - pivots[3 * p], rig.joints[3 * j + 1] - pivots[3 * p + 1],
                                  rig.joints[3 * j + 2] - pivots[3 * p + 2]);
      if (d < dist) dist = d, best = p;
    }
    EXPECT_FALSE(taken[best]) << "two joints at pivot " << best;
    taken[best] = 1;
    EXPECT_LT(dist, 1e-3 * diag) << "joint " << j << " is " << dist / diag << " of the diagonal from its pivot";
  }
}

// A torso (bone 0), a head (1) that turns about the neck, and an arm (2) that turns about the
// shoulder, both relative to the torso. The arm shares more skin with the head (6 blended vertices,
// α sum 3) than with the torso (1 vertex, 0.5), as CesiumMan's arms do with its neck bone, so a
// tree over shared weight alone hangs the arm from the head. The arm's motion against the torso
// is a turn about one point and against the head is not, so it must hang from the torso.
TEST(Skeleton, ParentIsTheBoneItTurnsAbout) {
  struct Vertex {
    float x, y;
    uint16_t a, b;  // two bones with half the weight each, or a == b for one bone
  };
  const std::vector<Vertex> verts = {
      {-0.5f, -0.5f, 0, 0}, {0.5f, -0.5f, 0, 0}, {0.5f, 0.5f, 0, 0}, {-0.5f, 0.5f, 0, 0},    // torso
      {-0.2f, 1.0f, 0, 1}, {0.0f, 1.0f, 0, 1}, {0.2f, 1.0f, 0, 1},                          // neck
      {-0.5f, 1.5f, 1, 1}, {0.5f, 1.5f, 1, 1}, {0.5f, 2.5f, 1, 1}, {-0.5f, 2.5f, 1, 1},      // head
      {0.9f, 1.2f, 1, 2}, {1.0f, 1.3f, 1, 2}, {1.1f, 1.4f, 1, 2}, {0.9f, 1.4f, 1, 2},       // arm and head
      {1.0f, 1.5f, 1, 2}, {1.1f, 1.2f, 1, 2},                                               //
      {0.8f, 0.8f, 0, 2},                                                                   // arm and torso
      {1.5f, 0.5f, 2, 2}, {2.5f, 0.5f, 2, 2}, {2.5f, 1.5f, 2, 2}, {1.5f, 1.5f, 2, 2}};     // arm
  const size_t V = verts.size(), J = 3, F = 8;
  MeshAnimation a;
  SkinWeights skin;
  skin.bones.assign(4 * V, 0);
  skin.weights.assign(4 * V, 0.0);
  for (size_t i = 0; i < V; ++i) {
    a.rest.insert(a.rest.end(), {verts[i].x, verts[i].y, 0.0f});
    skin.bones[4 * i] = verts[i].a, skin.bones[4 * i + 1] = verts[i].b;
    skin.weights[4 * i] = verts[i].a == verts[i].b ? 1.0 : 0.5;
    skin.weights[4 * i + 1] = verts[i].a == verts[i].b ? 0.0 : 0.5;
  }
  a.triangles = {0, 1, 2, 0, 2, 3, 7, 8, 9, 7, 9, 10, 18, 19, 20, 18, 20, 21};
  // Frame k: the torso still, the head turned by θ_k about the x axis through the neck (0, 1, 0),
  // the arm by φ_k about the z axis through the shoulder (0.8, 0.8, 0).
  std::vector<RigidTransform> tr(F * J);
  auto about = [](const Eigen::Quaterniond& q, const Eigen::Vector3d& pivot) {
    RigidTransform t;
    t.quat = {q.w(), q.x(), q.y(), q.z()};
    const Eigen::Vector3d shift = pivot - q * pivot;
    t.translation = {shift.x(), shift.y(), shift.z()};
    return t;
  };
  for (size_t k = 0; k < F; ++k) {
    const double theta = 0.6 * std::sin(0.9 * double(k)), phi = 0.8 * std::sin(1.7 * double(k) + 0.5);
    tr[k * J + 1] = about(Eigen::Quaterniond(Eigen::AngleAxisd(theta, Eigen::Vector3d::UnitX())), {0, 1, 0});
    tr[k * J + 2] = about(Eigen::Quaterniond(Eigen::AngleAxisd(phi, Eigen::Vector3d::UnitZ())), {0.8, 0.8, 0});
  }
  a.frames.assign(F * V * 3, 0.0f);
  for (size_t k = 0; k < F; ++k)
    for (size_t i = 0; i < V; ++i)
      for (int s = 0; s < 2; ++s) {
        const RigidTransform& t = tr[k * J + skin.bones[4 * i + size_t(s)]];
        const Eigen::Quaterniond q(t.quat[0], t.quat[1], t.quat[2], t.quat[3]);
        const Eigen::Vector3d y = q * Eigen::Vector3d(a.rest[3 * i], a.rest[3 * i + 1], 0.0) +
                                  Eigen::Vector3d(t.translation[0], t.translation[1], t.translation[2]);
        for (int c = 0; c < 3; ++c) a.frames[(k * V + i) * 3 + size_t(c)] += float(skin.weights[4 * i + size_t(s)] * y(c));
      }
  const double diag = bounding_box_diagonal(a.rest);
  EXPECT_LT(pivot_mismatch(tr, J, 0, 2, {0.8, 0.8, 0}, 0.03), 1e-9 * diag);
  EXPECT_GT(pivot_mismatch(tr, J, 1, 2, {1.0, 1.3, 0}, 0.03), 0.01 * diag);
  const Skeleton s = build_skeleton(a, skin, J, tr);
  std::set<std::pair<int, int>> edges;
  for (size_t j = 0; j < J; ++j)
    if (s.parents[j] >= 0) edges.insert({std::min(int(j), s.parents[j]), std::max(int(j), s.parents[j])});
  EXPECT_EQ(edges, (std::set<std::pair<int, int>>{{0, 1}, {0, 2}})) << "the arm hangs from the head";
  // The arm's joint is the shoulder it turns about.
  const double* q = &s.joints[3 * 2];
  EXPECT_LT(std::hypot(q[0] - 0.8, q[1] - 0.8, q[2]), 1e-6 * diag);
}

TEST(RigPose, LocalToGlobalReproducesGlobalTransforms) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(-1, 1);
  const size_t J = 7;
  std::vector<int32_t> parents = {-1, 0, 1, 1, 0, 4, 5};
  std::vector<double> joints(3 * J), g_rot(4 * J), g_trans(3 * J), l_rot(4 * J), l_trans(3 * J), back_rot(4 * J), back_trans(3 * J);
  for (double& x : joints) x = u(rng);
  for (double& x : g_trans) x = u(rng);
  for (size_t j = 0; j < J; ++j) {
    Eigen::Vector4d q(u(rng), u(rng), u(rng), u(rng));
    q.normalize();
    for (int c = 0; c < 4; ++c) g_rot[4 * j + size_t(c)] = q(c);
  }
  global_to_local<double>(parents, joints, g_rot, g_trans, l_rot, l_trans);
  local_to_global<double>(parents, joints, l_rot, l_trans, back_rot, back_trans);
  for (size_t j = 0; j < J; ++j) {
    double dot = 0;
    for (int c = 0; c < 4; ++c) dot += g_rot[4 * j + size_t(c)] * back_rot[4 * j + size_t(c)];
    EXPECT_NEAR(std::fabs(dot), 1.0, 1e-12);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(g_trans[3 * j + size_t(c)], back_trans[3 * j + size_t(c)], 1e-9);
  }
}

// The recovered weights against the true ones (V x B): each recovered bone is matched to the true
// bone it overlaps most (weight products summed over vertices), the weights of the recovered bones
// matched to one true bone are summed, and the absolute difference is averaged over V x B.
double weight_difference(const Rig& rig, const std::vector<double>& W, size_t B) {
  const size_t V = rig.vertex_count(), J = rig.bone_count();
  std::vector<double> overlap(J * B, 0.0);
  for (size_t i = 0; i < V; ++i)
    for (int s = 0; s < 4; ++s)
      for (size_t b = 0; b < B; ++b) overlap[rig.skin_bones[4 * i + size_t(s)] * B + b] += rig.skin_weights[4 * i + size_t(s)] * W[i * B + b];
  std::vector<size_t> match(J);
  for (size_t j = 0; j < J; ++j)
    match[j] = size_t(std::max_element(overlap.begin() + long(j * B), overlap.begin() + long((j + 1) * B)) - (overlap.begin() + long(j * B)));
  double mad = 0;
  for (size_t i = 0; i < V; ++i) {
    std::vector<double> mapped(B, 0.0);
    for (int s = 0; s < 4; ++s) mapped[match[rig.skin_bones[4 * i + size_t(s)]]] += rig.skin_weights[4 * i + size_t(s)];
    for (size_t b = 0; b < B; ++b) mad += std::fabs(mapped[b] - W[i * B + b]);
  }
  return mad / double(V * B);
}

TEST(SkinningData, CheburashkaAtElevenBones) {
  OSSIFY_REQUIRE_DATA(dir, "cheburashka-gt", true);
  auto a = test::load_cheburashka(dir);
  ASSERT_TRUE(a) << a.message();
  EncodeOptions o;
  o.bones = 11;
  auto r = encode(*a, o);
  ASSERT_TRUE(r) << r.message();
  expect_valid_skin(r->rig);
  std::printf("cheburashka 11 bones: erms %.4f (paper pipeline %.4f), %d iterations\n", r->metrics.erms, r->paper_erms,
              r->refine.iterations);
  // The target is erms < 0.05, out of reach at 4 influences (see
  // CheburashkaFromItsTrueBonesRecoversTheTrueWeights). Measured 0.734 with the defaults; the
  // defaults before the light-bone restarts and the re-seeding round gave 0.928. The floor sits
  // between: 16% above the measure, so losing either of those fails.
  EXPECT_LT(r->metrics.erms, 0.85);
  EXPECT_LT(r->metrics.erms, r->paper_erms);

  size_t B = 0;
  const std::vector<double> W = test::load_cheburashka_weights(dir, a->vertex_count(), B);
  ASSERT_EQ(B, 11u);
  const double mad = weight_difference(r->rig, W, B);
  std::printf("cheburashka 11 bones: mean absolute weight difference %.4f over %zu x %zu\n", mad, r->rig.vertex_count(), B);
  // The target is 0.02; measured 0.0393 (the clustering finds 8 of the 11 true bones).
  EXPECT_LT(mad, 0.045);
}

// Re-seeding restarts the bones that the clustering spent twice on one part. Measured with 4
// rounds: erms 0.618 and weight difference 0.0306, against 0.928 and 0.0393 with --reseed 0.
TEST(SkinningData, CheburashkaReseededFindsMoreOfTheTrueBones) {
  OSSIFY_REQUIRE_DATA(dir, "cheburashka-gt", true);
  auto a = test::load_cheburashka(dir);
  ASSERT_TRUE(a) << a.message();
  EncodeOptions o;
  o.bones = 11;
  o.reseed_rounds = 0;
  auto plain = encode(*a, o);
  ASSERT_TRUE(plain) << plain.message();
  o.reseed_rounds = 4;
  auto r = encode(*a, o);
  ASSERT_TRUE(r) << r.message();
  expect_valid_skin(r->rig);
  size_t B = 0;
  const std::vector<double> W = test::load_cheburashka_weights(dir, a->vertex_count(), B);
  const double mad = weight_difference(r->rig, W, B), plain_mad = weight_difference(plain->rig, W, B);
  std::printf("cheburashka 11 bones, 4 re-seeding rounds (%d kept): erms %.4f, mean absolute weight difference %.4f; "
              "without re-seeding %.4f, %.4f\n",
              r->reseed->rounds_kept, r->metrics.erms, mad, plain->metrics.erms, plain_mad);
  EXPECT_GE(r->reseed->rounds_kept, 1);
  // Re-seeding is what finds the bones: closer in fit and in weights than the same encode without it.
  EXPECT_LT(r->metrics.erms, plain->metrics.erms);
  EXPECT_LT(mad, plain_mad);
  EXPECT_LT(r->metrics.erms, 0.85);
  EXPECT_LT(mad, 0.035);
}

// Where the 4-influence model stands on cheburashka, apart from finding the bones. Its true rig
// blends up to 11 bones per vertex (a third of the vertices carry more than 4), so no skin of at
// most 4 influences reproduces it: the true weights cut to their 4 largest (renormalised) on the
// true transforms give erms 1.08, and the best 4-sparse weights on those transforms 0.73. From the
// true transforms, the weight solver and the refinement reach erms 0.415 and recover the true
// weights to a mean absolute difference of 0.0062: the gap to the full encode (0.931, 0.0393)
// is the clustering's choice of bones, not the solvers.
TEST(SkinningData, CheburashkaFromItsTrueBonesRecoversTheTrueWeights) {
  OSSIFY_REQUIRE_DATA(dir, "cheburashka-gt", true);
  auto a = test::load_cheburashka(dir);
  ASSERT_TRUE(a) << a.message();
  const size_t V = a->vertex_count(), F = a->frame_count();
  size_t J = 0;
  const std::vector<double> W = test::load_cheburashka_weights(dir, V, J);
  ASSERT_EQ(J, 11u);
  std::vector<RigidTransform> truth(F * J);
  for (size_t k = 0; k < F; ++k) {
    const std::vector<double> m = test::load_cheburashka_pose_transforms(dir, k + 1, J);
    ASSERT_EQ(m.size(), J * 12) << "pose " << k + 1;
    for (size_t j = 0; j < J; ++j) {
      Eigen::Matrix3d R;
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) R(r, c) = m[j * 12 + size_t(4 * r + c)];
      ASSERT_NEAR(R.determinant(), 1.0, 1e-6) << "the true bones are rigid";
      const Eigen::Quaterniond q(R);
      truth[k * J + j].quat = {q.w(), q.x(), q.y(), q.z()};
      truth[k * J + j].translation = {m[j * 12 + 3], m[j * 12 + 7], m[j * 12 + 11]};
    }
  }
  const double d = bounding_box_diagonal(a->rest);
  auto erms = [&](double squared) { return 1000.0 * std::sqrt(squared / (3.0 * double(F * V))) / d; };

  // The true weights cut to 4 influences.
  SkinWeights cut;
  cut.bones.assign(4 * V, 0);
  cut.weights.assign(4 * V, 0.0);
  size_t beyond_four = 0;
  for (size_t i = 0; i < V; ++i) {
    std::vector<uint16_t> order(J);
    std::iota(order.begin(), order.end(), uint16_t(0));
    std::sort(order.begin(), order.end(), [&](uint16_t x, uint16_t y) { return W[i * J + x] > W[i * J + y]; });
    if (W[i * J + order[4]] > 1e-4) ++beyond_four;
    double sum = 0;
    for (int s = 0; s < 4; ++s) sum += W[i * J + order[size_t(s)]];
    for (int s = 0; s < 4; ++s) cut.bones[4 * i + size_t(s)] = order[size_t(s)], cut.weights[4 * i + size_t(s)] = W[i * J + order[size_t(s)]] / sum;
  }
  const double cut_erms = erms(skinning_squared_error(*a, cut, truth, J));
  std::printf("cheburashka: %zu of %zu vertices carry more than 4 true bones; the true weights cut to 4: erms %.4f\n",
              beyond_four, V, cut_erms);
  EXPECT_GT(beyond_four, V / 4);
  EXPECT_GT(cut_erms, 0.5) << "the true rig is not a 4-influence rig";

  // Triangles on their heaviest true bone seed the locality rule.
  std::vector<uint32_t> labels(a->triangle_count());
  for (size_t t = 0; t < labels.size(); ++t) {
    double most = -1;
    for (size_t j = 0; j < J; ++j) {
      double w = 0;
      for (int c = 0; c < 3; ++c) w += W[a->triangles[3 * t + size_t(c)] * J + j];
      if (w > most) most = w, labels[t] = uint32_t(j);
    }
  }
  SkinningOptions so;
  SkinWeights skin = solve_skin_weights(*a, labels, J, truth, so);
  const double solved_erms = erms(skinning_squared_error(*a, skin, truth, J));
  std::vector<RigidTransform> tr = truth;
  RefineOptions ro;
  ro.skinning = so;
  auto report = refine_rig(*a, labels, J, tr, skin, ro);
  ASSERT_TRUE(report) << report.message();
  const double refined_erms = erms(report->squared_error.back());
  double mad = 0;
  for (size_t i = 0; i < V; ++i) {
    std::vector<double> w(J, 0.0);
    for (int s = 0; s < 4; ++s) w[skin.bones[4 * i + size_t(s)]] += skin.weights[4 * i + size_t(s)];
    for (size_t j = 0; j < J; ++j) mad += std::fabs(w[j] - W[i * J + j]);
  }
  mad /= double(V * J);
  std::printf("cheburashka from the true bones: solved erms %.4f, refined %.4f (%d iterations), weight difference %.4f\n",
              solved_erms, refined_erms, report->iterations, mad);
  EXPECT_LT(solved_erms, cut_erms) << "the best 4-sparse weights beat the cut true ones";
  EXPECT_LT(refined_erms, 0.5);
  EXPECT_LT(mad, 0.01) << "issue 4's target is 0.02";
}

// horse-gallop's animation into `var`; the test skips without the data.
#define OSSIFY_LOAD_HORSE_GALLOP(var)                       \
  OSSIFY_REQUIRE_DATA(var##_dir, "horse-gallop", true);     \
  auto var = load_mesh_animation(var##_dir);                \
  ASSERT_TRUE(var) << var.message()

// A row of Dem Bones' figures (1 thread, regularisers off; ../shared/data/README.md).
struct DemBonesRow {
  const char* dataset;
  int bones;
  double dem_bones_erms;
};

// Encodes each row with the defaults changed by `change`: a valid skin, and an erms at or below
// Dem Bones'. Under the sanitizers only the first row runs: the sweep is an accuracy check, which
// the release suite makes on every row, and one row takes every code path the others do (the two
// sweeps' every row took 228 s of the sanitized suite's test time, 2026-12-25).
template <class Change>
void expect_at_or_below_dem_bones(std::initializer_list<DemBonesRow> rows, const char* label, Change change) {
  std::vector<DemBonesRow> run(rows);
#ifdef OSSIFY_SANITIZED
  run.resize(std::min<size_t>(run.size(), 1));
  std::printf("sanitized build: the first of the rows only (the release suite runs every row)\n");
#endif
  for (const DemBonesRow& row : run) {
    OSSIFY_REQUIRE_DATA(dir, row.dataset, true);
    auto a = load_mesh_animation(dir);
    ASSERT_TRUE(a) << a.message();
    EncodeOptions o;
    o.bones = row.bones;
    change(o);
    auto r = encode(*a, o);
    ASSERT_TRUE(r) << r.message();
    expect_valid_skin(r->rig);
    std::printf("%s %d bones, %s: erms %.4f, Dem Bones %.3f\n", row.dataset, row.bones, label, r->metrics.erms, row.dem_bones_erms);
    EXPECT_LE(r->metrics.erms, row.dem_bones_erms) << row.dataset << " at " << row.bones << " bones";
  }
}

// Two re-seeding rounds on all eleven Dem Bones rows (issue 4's anchors: Dem Bones 1 thread,
// regularisers off): every one at or below Dem Bones' error. Measured on 2026-12-18: 0.56-0.99 of
// it, geometric mean 0.830, in 0.34-2.1 s per row against Dem Bones' 9.3-18.9 s. The default (one
// round kept) left horse-gallop 10 bones at 1.021 and horse-collapse 10 at 1.040 until rounds
// split the worst-fitted bone (2026-12-25: 0.975 and 0.973).
TEST(SkinningData, TwoReseedingRoundsBeatDemBonesOnEveryRow) {
  expect_at_or_below_dem_bones({{"horse-gallop", 10, 4.15}, {"horse-gallop", 20, 1.89}, {"horse-gallop", 30, 1.35},
                                {"horse-collapse", 10, 3.57}, {"horse-collapse", 20, 2.25}, {"cat-poses", 10, 4.63},
                                {"cat-poses", 15, 3.39}, {"cat-poses", 20, 2.58}, {"cat-poses", 25, 1.92},
                                {"lion-poses", 10, 4.93}, {"lion-poses", 21, 2.58}},
                               "--reseed 2", [](EncodeOptions& o) { o.reseed_rounds = 2; });
}

// The four rows where the defaults ended above Dem Bones until 2026-12-25 (horse-gallop and
// horse-collapse at 10 bones, pcow at 24, pdance at 10; the last two still are), with the schedule
// that `--effort best` adds: thorough, extrapolated and merged weight steps, one re-seeding round. Measured on
// 2026-12-25: 0.984, 0.929, 0.948 and 0.999 of Dem Bones' erms (all sixteen rows: 0.787-0.999,
// geometric mean 0.851), in 1.8-2.4 s per row.
TEST(SkinningData, TheAcceleratedThoroughScheduleBeatsDemBonesWhereTheDefaultsDoNot) {
  expect_at_or_below_dem_bones({{"horse-gallop", 10, 4.15}, {"horse-collapse", 10, 3.57}, {"pcow", 24, 2.321}, {"pdance", 10, 2.029}},
                               "thorough, extrapolated, merged",
                               [](EncodeOptions& o) { o.thorough_refine = o.extrapolate = o.merge_failed_steps = true; });
}

// The refinement ahead of the re-seeding stops early (reseed_after_gain). When no round is kept,
// it must still end where the refinement alone ends: horse-gallop at 9 bones rejects both rounds
// it tries (measured on 2026-12-25; horse-collapse at 10, this test's case until the second try,
// keeps its second). Before this was handled, horse-gallop at 10 bones, which rejected its round
// then, stayed at the early stop, erms 4.595 against 4.444.
TEST(SkinningData, RejectedReseedingEndsWhereTheRefinementAloneDoes) {
  OSSIFY_REQUIRE_DATA(dir, "horse-gallop", true);
  auto a = load_mesh_animation(dir);
  ASSERT_TRUE(a) << a.message();
  EncodeOptions o;
  o.bones = 9;  // both rounds tried are rejected (measured)
  o.reseed_rounds = 0;
  auto plain = encode(*a, o);
  o.reseed_rounds = 1;
  auto reseeded = encode(*a, o);
  ASSERT_TRUE(plain && reseeded);
  ASSERT_TRUE(reseeded->reseed);
  EXPECT_EQ(reseeded->reseed->rounds_tried, 2);
  EXPECT_EQ(reseeded->reseed->rounds_kept, 0);
  EXPECT_EQ(reseeded->refine.iterations, plain->refine.iterations);
  EXPECT_EQ(reseeded->rig.skin_weights, plain->rig.skin_weights);
  EXPECT_EQ(reseeded->rig.rotations, plain->rig.rotations);
  EXPECT_EQ(reseeded->metrics.erms, plain->metrics.erms);
}

// --tolerance with --reseed judges each bone count by its re-seeded rig: the search used to read
// the error before re-seeding, and so picked more bones than the tolerance needed.
TEST(SkinningData, ToleranceSearchJudgesTheReseededRig) {
  OSSIFY_LOAD_HORSE_GALLOP(a);
  EncodeOptions o;
  o.tolerance = 1.0;
  o.max_bones = 32;
  o.reseed_rounds = 1;
  o.polish_iterations = 0;  // so that the rig is the fit the search judged
  auto r = encode(*a, o);
  ASSERT_TRUE(r) << r.message();
  const int bones = int(r->rig.bone_count());
  std::printf("horse-gallop, tolerance 1.0 with re-seeding: %d bones, erms %.4f; tried", bones, r->metrics.erms);
  for (auto [n, e] : r->tolerance_search) std::printf(" %d:%.4f", n, e);
  std::printf("\n");
  ASSERT_TRUE(r->reseed);
  EXPECT_EQ(r->reseed->rounds_kept, 1);
  EXPECT_LE(r->metrics.erms, 1.0);
  const auto judged = std::find_if(r->tolerance_search.begin(), r->tolerance_search.end(), [&](auto p) { return p.first == bones; });
  ASSERT_NE(judged, r->tolerance_search.end());
  EXPECT_NEAR(judged->second, r->metrics.erms, 1e-3 * r->metrics.erms);
  // One bone fewer misses the tolerance (the search's answer is the smallest count it found).
  for (auto [n, e] : r->tolerance_search) {
    if (n < bones) {
      EXPECT_GT(e, 1.0) << n << " bones";
    }
  }
}

// Every joint of the rig inside the bounding box of its rest positions.
void expect_joints_inside_rest_box(const Rig& rig) {
  float lo[3] = {1e30f, 1e30f, 1e30f}, hi[3] = {-1e30f, -1e30f, -1e30f};
  for (size_t i = 0; i < rig.rest_positions.size(); ++i)
    lo[i % 3] = std::min(lo[i % 3], rig.rest_positions[i]), hi[i % 3] = std::max(hi[i % 3], rig.rest_positions[i]);
  for (size_t j = 0; j < rig.bone_count(); ++j)
    for (int c = 0; c < 3; ++c) {
      EXPECT_GE(rig.joints[3 * j + size_t(c)], lo[c]) << "bone " << j;
      EXPECT_LE(rig.joints[3 * j + size_t(c)], hi[c]) << "bone " << j;
    }
}

TEST(SkinningData, HorseGallopAtThirtyBonesBeatsDemBones) {
  OSSIFY_LOAD_HORSE_GALLOP(a);
  EncodeOptions o;
  o.bones = 30;
  auto r = encode(*a, o);
  ASSERT_TRUE(r) << r.message();
  expect_valid_skin(r->rig);
  std::printf("horse-gallop 30 bones: erms %.4f (paper pipeline %.4f), %d iterations\n", r->metrics.erms,
              r->paper_erms, r->refine.iterations);
  EXPECT_LE(r->metrics.erms, 1.35);  // Dem Bones' best setting, measured on this machine
  // Issue 4's target, with the default round of re-seeding (measured 0.854; 1.007 without it).
  // Its other half, encode() in under 1 s, is BM_EncodeHorseGallop30's (913-950 ms).
  EXPECT_LE(r->metrics.erms, 1.0);

  // Stored in the default quantization, the rig loses under 2% of its erms; lossless is exact.
  auto bytes = encode_rig_file(r->rig);
  ASSERT_TRUE(bytes) << bytes.message();
  auto stored = load_rig(*bytes);
  ASSERT_TRUE(stored) << stored.message();
  auto stored_error = rig_error(*stored, *a);
  ASSERT_TRUE(stored_error) << stored_error.message();
  const SizeMetrics size = size_metrics(bytes->size(), a->frame_count(), a->vertex_count(), a->triangle_count());
  std::printf("horse-gallop 30 bones stored: %zu bytes, ratio %.1f:1, %.3f bpvf, erms %.4f (float %.4f)\n",
              size.file_bytes, size.ratio, size.bpvf, stored_error->erms, r->metrics.erms);
  EXPECT_LT(stored_error->erms, 1.02 * r->metrics.erms);
  EXPECT_GT(size.ratio, 50.0);
  // What `encode -o` writes: the smallest file on the quantization ladder within 2% of erms.
  auto smallest = encode_rig_file_smallest_within_budget(r->rig, *a, 0.02);
  ASSERT_TRUE(smallest) << smallest.message();
  const SizeMetrics small_size = size_metrics(smallest->bytes.size(), a->frame_count(), a->vertex_count(), a->triangle_count());
  std::printf("horse-gallop 30 bones, ladder level %d: %zu bytes, ratio %.2f:1, erms %.4f\n", smallest->level,
              small_size.file_bytes, small_size.ratio, smallest->stored.erms);
  EXPECT_LE(smallest->stored.erms, 1.02 * r->metrics.erms);
  EXPECT_GE(small_size.ratio, 60.0);  // issue 6's floor
  RigQuantization lossless;
  lossless.lossless = true;
  auto exact = load_rig(*encode_rig_file(r->rig, lossless));
  ASSERT_TRUE(exact) << exact.message();
  EXPECT_EQ(exact->rotations, r->rig.rotations);
  EXPECT_EQ(exact->skin_weights, r->rig.skin_weights);
  // One connected tree with every joint inside the bounding box.
  EXPECT_EQ(std::count(r->rig.parents.begin(), r->rig.parents.end(), -1), 1);
  // A torso bone as root: its vertices centre within 10% of the diagonal of the mesh's centre,
  // and it stands between the front and the hind legs (the four lowest bones, the hooves, hang
  // in more than one of its subtrees), which neither the head nor a leg does.
  const size_t J = r->rig.bone_count();
  std::vector<double> mass(J, 0.0), centre(3 * J, 0.0);
  for (size_t n = 0; n < r->rig.skin_weights.size(); ++n) {
    const size_t j = r->rig.skin_bones[n];
    mass[j] += r->rig.skin_weights[n];
    for (int c = 0; c < 3; ++c) centre[3 * j + size_t(c)] += r->rig.skin_weights[n] * a->rest[3 * (n / 4) + size_t(c)];
  }
  for (size_t j = 0; j < J; ++j)
    for (int c = 0; c < 3; ++c) centre[3 * j + size_t(c)] /= std::max(mass[j], 1e-12);
  double mean[3] = {0, 0, 0};
  for (size_t i = 0; i < a->rest.size(); ++i) mean[i % 3] += double(a->rest[i]) / double(a->vertex_count());
  const double diag2 = std::pow(bounding_box_diagonal(a->rest), 2);
  const size_t root = size_t(std::find(r->rig.parents.begin(), r->rig.parents.end(), -1) - r->rig.parents.begin());
  double off2 = 0;
  for (int c = 0; c < 3; ++c) off2 += (centre[3 * root + size_t(c)] - mean[c]) * (centre[3 * root + size_t(c)] - mean[c]);
  std::vector<size_t> by_height(J);
  std::iota(by_height.begin(), by_height.end(), size_t(0));
  std::sort(by_height.begin(), by_height.end(), [&](size_t x, size_t y) { return centre[3 * x + 1] < centre[3 * y + 1]; });
  std::set<size_t> subtrees;  // the root's children above the hooves
  for (size_t n = 0; n < 4; ++n) {
    size_t j = by_height[n];
    for (size_t guard = 0; r->rig.parents[j] >= 0 && size_t(r->rig.parents[j]) != root && guard < J; ++guard) j = size_t(r->rig.parents[j]);
    subtrees.insert(j);
  }
  std::printf("horse-gallop 30 bones: root %zu sits %.1f%% of the diagonal from the centre; the hooves hang in %zu of its subtrees\n",
              root, 100 * std::sqrt(off2 / diag2), subtrees.size());
  EXPECT_LT(std::sqrt(off2 / diag2), 0.1);
  EXPECT_GE(subtrees.size(), 2u);
  expect_joints_inside_rest_box(r->rig);
}


// The weight step on a real mesh, from the clustering's bones and again after a few refinement
// iterations (from the previous weights, as the refinement calls it), at 30 bones and at 80 (more
// than one 64-bit word of bones per vertex): it takes several locality rounds, and its result
// meets the rule everywhere.
TEST(SkinningData, HorseGallopWeightsMeetTheLocalityRule) {
  OSSIFY_LOAD_HORSE_GALLOP(a);
  for (size_t J : {size_t(30), size_t(80)}) {
    auto c = cluster_faces(*a, {.target_clusters = int(J)});
    ASSERT_TRUE(c) << c.message();
    std::vector<uint32_t> labels = c->labels;
    std::vector<RigidTransform> tr = c->transforms;
    SkinningOptions so;
    SkinWeights skin = solve_skin_weights(*a, labels, J, tr, so);
    std::printf("horse-gallop %zu bones: %d locality rounds, %zu weights dropped\n", J, skin.locality_rounds, skin.locality_dropped);
    EXPECT_GE(skin.locality_rounds, 2) << J << " bones";
    EXPECT_LT(skin.locality_rounds, 32) << "converged";
    EXPECT_EQ(weights_breaking_locality(*a, labels, J, skin), 0u) << J << " bones";
    RefineOptions ro;
    ro.max_iterations = 3;
    ASSERT_TRUE(refine_rig(*a, labels, J, tr, skin, ro));
    const SkinWeights again = solve_skin_weights(*a, labels, J, tr, so, &skin);
    std::printf("  after 3 iterations: %d locality rounds, %zu weights dropped\n", again.locality_rounds, again.locality_dropped);
    EXPECT_GE(again.locality_rounds, 2) << J << " bones";
    EXPECT_LT(again.locality_rounds, 32) << "converged";
    EXPECT_EQ(weights_breaking_locality(*a, labels, J, again), 0u) << J << " bones";
  }
}

// Growing weights from the neighbours (the polish's growth) on a refined horse-gallop rig keeps
// the locality rule, never raises the error, takes no vertex past max_influences, drops no bone,
// joins no pair of bones that shared no vertex, and does not depend on the thread count. Measured:
// a few hundred vertices grow in each of the first steps.
// The growth tests' starting state: clustered into J bones, weights solved, then 6 refinement
// iterations (short of convergence, so that vertices still have bones to gain).
struct BrieflyRefined {
  std::vector<uint32_t> labels;
  std::vector<RigidTransform> tr;
  SkinWeights skin;
};
std::optional<BrieflyRefined> refine_briefly(const MeshAnimation& a, size_t J) {
  auto c = cluster_faces(a, {.target_clusters = int(J)});
  if (!c) return ADD_FAILURE() << c.message(), std::nullopt;
  BrieflyRefined r{c->labels, c->transforms, {}};
  r.skin = solve_skin_weights(a, r.labels, J, r.tr, SkinningOptions{});
  RefineOptions ro;
  ro.max_iterations = 6;
  auto refined = refine_rig(a, r.labels, J, r.tr, r.skin, ro);
  if (!refined) return ADD_FAILURE() << refined.message(), std::nullopt;
  return r;
}

TEST(SkinningData, GrowingFromNeighboursKeepsLocality) {
  OSSIFY_LOAD_HORSE_GALLOP(a);
  const size_t J = 30;
  auto start = refine_briefly(*a, J);
  ASSERT_TRUE(start);
  const std::vector<uint32_t>& labels = start->labels;
  const std::vector<RigidTransform>& tr = start->tr;
  const SkinWeights& skin = start->skin;
  ASSERT_EQ(weights_breaking_locality(*a, labels, J, skin), 0u);
  const MeshEdges edges = mesh_edges(*a);
  auto pairs_of = [&](const SkinWeights& s) {
    std::vector<uint8_t> p(J * J, 0);
    for (size_t i = 0; i < a->vertex_count(); ++i)
      for (int x = 0; x < 4 && s.weights[4 * i + size_t(x)] > 0; ++x)
        for (int z = 0; z < 4 && s.weights[4 * i + size_t(z)] > 0; ++z) p[s.bones[4 * i + size_t(x)] * J + s.bones[4 * i + size_t(z)]] = 1;
    return p;
  };
  for (int max_influences : {4, 2}) {
    SCOPED_TRACE("max_influences " + std::to_string(max_influences));
    SkinWeights grown = skin, grown_one_thread = skin;
    double error = skinning_squared_error(*a, skin, tr, J);
    const size_t n = grow_weights_from_neighbours(*a, J, tr, grown, edges, max_influences, 2);
    grow_weights_from_neighbours(*a, J, tr, grown_one_thread, edges, max_influences, 1);
    std::printf("horse-gallop 30 bones, up to %d influences: %zu vertices grew\n", max_influences, n);
    EXPECT_GT(n, 0u);
    EXPECT_EQ(grown.bones, grown_one_thread.bones);
    EXPECT_EQ(grown.weights, grown_one_thread.weights);
    EXPECT_LE(skinning_squared_error(*a, grown, tr, J), error);
    EXPECT_EQ(weights_breaking_locality(*a, labels, J, grown), 0u);
    const std::vector<uint8_t> before = pairs_of(skin), after = pairs_of(grown);
    for (size_t p = 0; p < J * J; ++p) EXPECT_LE(after[p], before[p]) << "bones " << p / J << " and " << p % J;
    for (size_t i = 0; i < a->vertex_count(); ++i) {
      int had = 0, has = 0;
      for (int s = 0; s < 4; ++s) {
        had += skin.weights[4 * i + size_t(s)] > 0, has += grown.weights[4 * i + size_t(s)] > 0;
        if (skin.weights[4 * i + size_t(s)] > 0) {
          bool kept = false;
          for (int t = 0; t < 4; ++t) kept |= grown.weights[4 * i + size_t(t)] > 0 && grown.bones[4 * i + size_t(t)] == skin.bones[4 * i + size_t(s)];
          EXPECT_TRUE(kept) << "vertex " << i << " lost bone " << skin.bones[4 * i + size_t(s)];
        }
      }
      EXPECT_TRUE(has == had || (has == had + 1 && has <= max_influences)) << "vertex " << i;
    }
    for (size_t i = 0; i < a->vertex_count(); ++i) {
      double sum = 0;
      for (int s = 0; s < 4; ++s) {
        EXPECT_GE(grown.weights[4 * i + size_t(s)], 0.0);
        sum += grown.weights[4 * i + size_t(s)];
      }
      EXPECT_NEAR(sum, 1.0, 1e-6) << "vertex " << i;
    }
  }
  // Past 8,192 bones the pairs are looked up in sorted keys, not a bit table: the same skin with
  // every bone renumbered j -> j + 9000 (the bones below are idle) grows the same way.
  const size_t big = J + 9000, F = a->frame_count();
  std::vector<RigidTransform> tr_big(F * big);
  for (size_t k = 0; k < F; ++k)
    for (size_t j = 0; j < J; ++j) tr_big[k * big + j + 9000] = tr[k * J + j];
  SkinWeights small = skin, renumbered = skin;
  for (uint16_t& b : renumbered.bones) b = uint16_t(b + 9000);
  const size_t n_small = grow_weights_from_neighbours(*a, J, tr, small, edges);
  const size_t n_big = grow_weights_from_neighbours(*a, big, tr_big, renumbered, edges);
  EXPECT_EQ(n_small, n_big);
  EXPECT_EQ(renumbered.weights, small.weights);
  for (size_t n = 0; n < small.bones.size(); ++n) {
    if (small.weights[n] > 0) {
      EXPECT_EQ(renumbered.bones[n], small.bones[n] + 9000) << "slot " << n;
    }
  }
}

// Whether vertex i of `s` has a non-zero weight on bone j.
static bool carries(const SkinWeights& s, size_t i, uint32_t j) {
  for (int x = 0; x < 4; ++x)
    if (s.weights[4 * i + size_t(x)] > 0 && s.bones[4 * i + size_t(x)] == j) return true;
  return false;
}

// The polish converges linearly, as the alternation does; carried on by extrapolation it fits
// closer in the same steps, and its invariants hold (no vertex loses a bone, the locality rule).
TEST(SkinningData, ExtrapolatedPolishFitsCloserInTheSameSteps) {
  OSSIFY_LOAD_HORSE_GALLOP(a);
  const size_t J = 30;
  auto start = refine_briefly(*a, J);
  ASSERT_TRUE(start);
  const int steps = EncodeOptions{}.polish_iterations;
  std::vector<RigidTransform> tr_plain = start->tr, tr_on = start->tr;
  SkinWeights plain = start->skin, on = start->skin;
  auto p = polish_rig(*a, J, tr_plain, plain, steps, 0.0, 2, {}, 4, false);
  auto e = polish_rig(*a, J, tr_on, on, steps, 0.0, 2, {}, 4, true);
  ASSERT_TRUE(p && e);
  std::printf("horse-gallop 30 bones, %d polish steps from %.2f: plain %.3f, extrapolated %.3f (%d steps carried on)\n", steps,
              p->squared_error.front(), p->squared_error.back(), e->squared_error.back(), e->extrapolated);
  EXPECT_EQ(p->extrapolated, 0);
  EXPECT_GT(e->extrapolated, 0);
  expect_non_increasing(e->squared_error);
  EXPECT_LT(e->squared_error.back(), p->squared_error.back());
  EXPECT_EQ(weights_breaking_locality(*a, start->labels, J, on), 0u);
  for (size_t i = 0; i < a->vertex_count(); ++i)
    for (int x = 0; x < 4; ++x)
      if (start->skin.weights[4 * i + size_t(x)] > 0) {
        EXPECT_TRUE(carries(on, i, start->skin.bones[4 * i + size_t(x)])) << "vertex " << i << " lost bone " << start->skin.bones[4 * i + size_t(x)];
      }
}

// A polish step grows twice: a bone may reach a vertex two rings away from every vertex that carried
// it, which one pass of grow_weights_from_neighbours (a neighbour's bone only) cannot do. The
// invariants of growth hold for the step as a whole.
TEST(SkinningData, PolishStepSpreadsABoneTwoRings) {
  OSSIFY_LOAD_HORSE_GALLOP(a);
  const size_t J = 30;
  auto start = refine_briefly(*a, J);
  ASSERT_TRUE(start);
  std::vector<RigidTransform> tr = start->tr;
  SkinWeights skin = start->skin;
  const SkinWeights& input = start->skin;
  auto polished = polish_rig(*a, J, tr, skin, 1, 0.0, 2, {}, 4);
  ASSERT_TRUE(polished) << polished.message();
  ASSERT_EQ(polished->iterations, 1);
  EXPECT_LE(polished->squared_error.back(), polished->squared_error.front());
  EXPECT_EQ(weights_breaking_locality(*a, start->labels, J, skin), 0u);
  const MeshEdges edges = mesh_edges(*a);
  size_t gained = 0, two_rings = 0;
  for (size_t i = 0; i < a->vertex_count(); ++i)
    for (int x = 0; x < 4; ++x) {
      const uint32_t j = skin.bones[4 * i + size_t(x)];
      if (!(skin.weights[4 * i + size_t(x)] > 0) || carries(input, i, j)) continue;
      ++gained;
      bool from_neighbour = false;
      for (uint32_t k = edges.begin[i]; k < edges.begin[i + 1]; ++k) from_neighbour |= carries(input, edges.neighbours[k], j);
      two_rings += !from_neighbour;
    }
  std::printf("horse-gallop 30 bones, one polish step: %zu bones gained, %zu of them two rings out\n", gained, two_rings);
  EXPECT_EQ(gained, polished->grown);
  EXPECT_GT(two_rings, 0u);
}

// A vertex on no triangle (a stray point in an OBJ, say) is joined to no bone's triangles, so no
// weight of it could pass the rule: it keeps its fit instead of being re-solved round after round
// (which took the 8 rounds the loop used to stop at, and 32 once the rounds ran until nothing
// changed), and every other vertex still meets the rule.
// The locality rule walks these lists: every neighbour along a triangle edge once, ascending, and
// never the vertex itself (a degenerate triangle repeats a corner).
TEST(MeshEdges, ListEachNeighbourOnceInOrder) {
  MeshAnimation a;
  a.rest.assign(3 * 7, 0.0f);
  a.frames = a.rest;
  a.triangles = {0, 1, 2, 0, 2, 3, 2, 0, 1, 4, 4, 5};  // vertex 6 is on no triangle
  // Two pieces, 0-3 and 4-5, joined by one bridge between their first vertices (every position
  // is the same, so the spanning tree's first sampled pair is the closest).
  const std::vector<std::vector<uint32_t>> expected = {{1, 2, 3, 4}, {0, 2}, {0, 1, 3}, {0, 2}, {0, 5}, {4}, {}};
  const MeshEdges e = mesh_edges(a);
  EXPECT_EQ(e.bridges, (std::vector<std::pair<uint32_t, uint32_t>>{{0, 4}}));
  ASSERT_EQ(e.begin.size(), 8u);
  for (size_t i = 0; i < 7; ++i)
    EXPECT_EQ(std::vector<uint32_t>(e.neighbours.begin() + e.begin[i], e.neighbours.begin() + e.begin[i + 1]), expected[i])
        << "vertex " << i;
  EXPECT_EQ(e.neighbours.size(), size_t(e.begin[7]));
}

// The lists are sorted on the threads: a grid large enough to be split gives the same lists on
// 1, 2 and 3 threads, and an inner vertex has its 6 grid neighbours.
TEST(MeshEdges, SameListsAtAnyThreadCount) {
  constexpr uint32_t N = 60;  // N x N vertices, two triangles per cell
  MeshAnimation a;
  a.rest.assign(3 * N * N, 0.0f);
  a.frames = a.rest;
  for (uint32_t y = 0; y + 1 < N; ++y)
    for (uint32_t x = 0; x + 1 < N; ++x) {
      const uint32_t v = y * N + x;
      a.triangles.insert(a.triangles.end(), {v, v + 1, v + N, v + 1, v + N + 1, v + N});
    }
  const MeshEdges one = mesh_edges(a, 1);
  for (int threads : {2, 3}) {
    const MeshEdges more = mesh_edges(a, threads);
    EXPECT_EQ(more.begin, one.begin) << threads << " threads";
    EXPECT_EQ(more.neighbours, one.neighbours) << threads << " threads";
  }
  const uint32_t inner = 30 * N + 30;
  EXPECT_EQ(std::vector<uint32_t>(one.neighbours.begin() + one.begin[inner], one.neighbours.begin() + one.begin[inner + 1]),
            (std::vector<uint32_t>{inner - N, inner - N + 1, inner - 1, inner + 1, inner + N - 1, inner + N}));
}

TEST(Skinning, LocalityLeavesAVertexOnNoTriangleAlone) {
  std::vector<int> part;
  MeshAnimation tube = test::jointed_tube(3, 8, &part);
  const size_t V = tube.vertex_count(), F = tube.frame_count(), T = tube.triangle_count(), J = 3;
  MeshAnimation a = tube;
  a.rest.insert(a.rest.end(), {0.5f, 2.0f, 0.0f});
  a.frames.clear();
  for (size_t k = 0; k < F; ++k) {
    a.frames.insert(a.frames.end(), tube.frame(k).begin(), tube.frame(k).end());
    a.frames.insert(a.frames.end(), {0.5f, 2.0f + 0.1f * float(k), 0.0f});
  }
  ASSERT_EQ(a.vertex_count(), V + 1);
  std::vector<uint32_t> labels(T);
  for (size_t f = 0; f < T; ++f) labels[f] = uint32_t(part[f] < 0 ? 1 : part[f]);
  const std::vector<RigidTransform> tr = fit_cluster_transforms(a, labels, J);
  const SkinWeights skin = solve_skin_weights(a, labels, J, tr, SkinningOptions{});
  EXPECT_LT(skin.locality_rounds, 8);
  EXPECT_EQ(weights_breaking_locality(a, labels, J, skin), 0u);
  double sum = 0;
  for (int s = 0; s < 4; ++s) sum += skin.weights[4 * V + size_t(s)];
  EXPECT_NEAR(sum, 1.0, 1e-9) << "the stray vertex keeps a convex fit";
}

TEST(SkinningData, HorseGallopWithAttachedJoints) {
  OSSIFY_LOAD_HORSE_GALLOP(a);
  EncodeOptions o;
  o.bones = 30;
  o.attach_joints = true;
  auto r = encode(*a, o);
  ASSERT_TRUE(r) << r.message();
  expect_valid_skin(r->rig);
  ASSERT_TRUE(r->joint_refit.has_value());
  const double drift = local_translation_drift(r->rig);
  auto bytes = encode_rig_file_smallest_within_budget(r->rig, *a, 0.02);
  ASSERT_TRUE(bytes) << bytes.message();
  const SizeMetrics size = size_metrics(bytes->bytes.size(), a->frame_count(), a->vertex_count(), a->triangle_count());
  std::printf("horse-gallop 30 bones, joints attached: erms %.4f (%.4f before attaching), %d iterations, "
              "local translations drift %.2g of the diagonal, file %.1f:1\n",
              r->metrics.erms, r->free_erms, r->joint_refit->iterations, drift, size.ratio);
  EXPECT_LT(drift, 1e-5);  // fixed bone lengths, to float round-off
  const auto& trace = r->joint_refit->squared_error;
  for (size_t n = 1; n < trace.size(); ++n) EXPECT_LE(trace[n], trace[n - 1]) << "iteration " << n;
  // What attaching costs: measured 1.049 -> 1.388 erms.
  EXPECT_LT(r->metrics.erms, 1.45);
  EXPECT_GE(size.ratio, 60.0);
  expect_joints_inside_rest_box(r->rig);
}

TEST(SkinningData, HorseGallopThoroughReachesOneErms) {
  OSSIFY_LOAD_HORSE_GALLOP(a);
  EncodeOptions o;
  o.bones = 30;
  o.thorough_refine = true;
  auto r = encode(*a, o);
  ASSERT_TRUE(r) << r.message();
  expect_valid_skin(r->rig);
  std::printf("horse-gallop 30 bones, thorough: erms %.4f, %d + %d iterations\n", r->metrics.erms,
              r->refine.unconstrained_iterations, r->refine.iterations);
  EXPECT_LE(r->metrics.erms, 1.0);  // issue 4's target (Dem Bones' best: 1.35)
}

// CesiumMan at 19 bones puts 63% of its vertices on the torso bone, and the refinement leaves 4
// bones with 6.7 to 27.7 vertices' weight of the 172 an average bone carries: parts of no one's,
// blending at their neighbours' edges. They count as idle (idle_bones: under a tenth of that
// share) and are restarted on the worst-fitted patches, which fits the man closer. Measured on
// 2026-12-18 without re-seeding: erms 0.395 -> 0.246 (the skeleton test has the tree).
TEST(SkinningData, CesiumManRestartsItsLightBones) {
  const std::string path = ::ossify::test::bundled_cesium_man();
  auto a = load_mesh_animation(path);
  ASSERT_TRUE(a) << a.message();
  std::optional<EncodeResult> kept, restarted;
  for (bool restart : {false, true}) {
    EncodeOptions o;
    o.bones = 19, o.reseed_rounds = 0, o.restart_idle_bones = restart;
    auto r = encode(*a, o);
    ASSERT_TRUE(r) << r.message();
    (restart ? restarted : kept) = std::move(*r);
  }
  auto light = [](const EncodeResult& r) {
    SkinWeights skin;
    skin.bones = r.rig.skin_bones;
    skin.weights.assign(r.rig.skin_weights.begin(), r.rig.skin_weights.end());
    return idle_bones(skin, r.rig.parents.size()).size();
  };
  std::printf("CesiumMan 19 bones: %zu light bones, erms %.4f; restarted (%d of %d rounds kept): %zu, erms %.4f\n", light(*kept),
              kept->metrics.erms, restarted->idle_restarts ? restarted->idle_restarts->rounds_kept : 0,
              restarted->idle_restarts ? restarted->idle_restarts->rounds_tried : 0, light(*restarted), restarted->metrics.erms);
  EXPECT_GE(light(*kept), 2u);
  EXPECT_FALSE(kept->idle_restarts);
  ASSERT_TRUE(restarted->idle_restarts);
  EXPECT_GE(restarted->idle_restarts->rounds_kept, 2);
  EXPECT_LT(light(*restarted), light(*kept));
  EXPECT_LT(restarted->metrics.erms, 0.7 * kept->metrics.erms);
}

// The Fox's Run at 24 bones has idle bones whose restarts all fail, and its re-seeding round is not
// kept either. The restarts after the round would start from the same rig and try the same patches
// again, so they do not run: four rounds tried, not eight, and the rig is the one those four left.
TEST(Skinning, IdleRestartsAreNotRepeatedOnAnUnchangedRig) {
  LoadOptions lo;
  lo.weld = true;
  auto run = load_clips({std::string(OSSIFY_SOURCE_DIR) + "/samples/data/Fox.glb"}, lo, {"Run"});
  ASSERT_TRUE(run) << run.message();
  EncodeOptions o;
  o.bones = 24;
  auto r = encode(*run, o);
  ASSERT_TRUE(r) << r.message();
  ASSERT_TRUE(r->idle_restarts && r->reseed);
  std::printf("Fox Run, 24 bones: %d of %d idle restarts kept, %d of %d re-seeding rounds, erms %.4f\n",
              r->idle_restarts->rounds_kept, r->idle_restarts->rounds_tried, r->reseed->rounds_kept, r->reseed->rounds_tried,
              r->metrics.erms);
  ASSERT_EQ(r->idle_restarts->rounds_kept, 0) << "the case this test is for";
  ASSERT_EQ(r->reseed->rounds_kept, 0);
  EXPECT_EQ(r->idle_restarts->rounds_tried, 4);
  EXPECT_EQ(r->idle_restarts->squared_error.size(), 1u);
}

TEST(SkinningData, CesiumManIsWeldedAndFitsWell) {
  const std::string path = ::ossify::test::bundled_cesium_man();
  auto a = load_mesh_animation(path);
  ASSERT_TRUE(a) << a.message();
  EncodeOptions o;
  o.bones = 19;
  auto r = encode(*a, o);
  ASSERT_TRUE(r) << r.message();
  EXPECT_EQ(r->rig.vertex_count(), a->vertex_count());  // the input's vertex order is kept
  expect_valid_skin(r->rig);
  // Welded: the file's seams split 3,273 vertices that move as 2,338, and the encoder fits the
  // welded mesh, so every copy of a welded vertex carries exactly its weights. Fitted unwelded,
  // the copies on either side of a seam would get weights of their own.
  const WeldResult weld = weld_coincident_vertices(*a);
  ASSERT_LT(weld.animation.vertex_count(), a->vertex_count());
  size_t copies = 0;
  for (size_t i = 0; i < a->vertex_count(); ++i) {
    const size_t first = weld.welded_to_original[weld.original_to_welded[i]];
    if (first == i) continue;
    ++copies;
    for (int s = 0; s < 4; ++s) {
      EXPECT_EQ(r->rig.skin_weights[4 * i + size_t(s)], r->rig.skin_weights[4 * first + size_t(s)]) << "vertex " << i;
      EXPECT_EQ(r->rig.skin_bones[4 * i + size_t(s)], r->rig.skin_bones[4 * first + size_t(s)]) << "vertex " << i;
    }
  }
  EXPECT_EQ(copies, a->vertex_count() - weld.animation.vertex_count());
  std::printf("CesiumMan 19 bones: erms %.4f\n", r->metrics.erms);
  // Measured 0.081; 0.246 without the re-seeding round and 0.395 before the light bones'
  // restarts. The floor, 50% above the measure, fails if either is lost.
  EXPECT_LT(r->metrics.erms, 0.12);
}
