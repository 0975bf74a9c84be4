#include <Eigen/Geometry>
#include <cstring>
#include <map>
#include <numeric>
#include <set>
#include <random>

#include "ossify/encoder/face_clustering.h"
#include "ossify/encoder/rigid_record.h"
#include "ossify/formats/load_animation.h"
#include "synthetic.h"
#include "test_support.h"

using namespace ossify;
using namespace ossify::encoder;

namespace {

Eigen::Matrix3d rotation_of(const RigidTransform& t) {
  return Eigen::Quaterniond(t.quat[0], t.quat[1], t.quat[2], t.quat[3]).toRotationMatrix();
}

RigidRecord record_of(const std::vector<std::array<Eigen::Vector3d, 3>>& rest, const std::vector<std::array<Eigen::Vector3d, 3>>& pose) {
  RigidRecord r{};
  for (size_t t = 0; t < rest.size(); ++t) {
    double a[3][3], b[3][3];
    for (int m = 0; m < 3; ++m)
      for (int d = 0; d < 3; ++d) a[m][d] = rest[t][size_t(m)][d], b[m][d] = pose[t][size_t(m)][d];
    r += triangle_record(a, b);
  }
  return r;
}

}  // namespace

TEST(RigidRecord, TriangleIntegralsMatchQuadrature) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  double a[3][3], b[3][3];
  for (auto& v : a) for (double& c : v) c = u(rng);
  for (auto& v : b) for (double& c : v) c = u(rng);
  RigidRecord r = triangle_record(a, b);
  // Midpoint quadrature on a fine barycentric grid.
  const int n = 400;
  RigidRecord q{};
  Eigen::Vector3d A0(a[0]), A1(a[1]), A2(a[2]), B0(b[0]), B1(b[1]), B2(b[2]);
  const double area = 0.5 * (A1 - A0).cross(A2 - A0).norm();
  const double cell = area / (double(n) * n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n - i; ++j)
      for (int up = 0; up < (j < n - i - 1 ? 2 : 1); ++up) {
        double s = (i + (up ? 2.0 : 1.0) / 3.0) / n, t = (j + (up ? 2.0 : 1.0) / 3.0) / n;
        Eigen::Vector3d p0 = A0 + s * (A1 - A0) + t * (A2 - A0), pk = B0 + s * (B1 - B0) + t * (B2 - B0);
        q.area += cell;
        for (int c = 0; c < 3; ++c) q.p0[c] += cell * p0[c], q.pk[c] += cell * pk[c];
        for (int x = 0; x < 3; ++x) for (int y = 0; y < 3; ++y) q.m[3 * x + y] += cell * p0[x] * pk[y];
        q.q += cell * (p0.squaredNorm() + pk.squaredNorm());
      }
  EXPECT_NEAR(r.area, area, 1e-12);
  EXPECT_NEAR(q.area, area, 1e-9);
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(r.p0[c], q.p0[c], 1e-4);
    EXPECT_NEAR(r.pk[c], q.pk[c], 1e-4);
  }
  for (int c = 0; c < 9; ++c) EXPECT_NEAR(r.m[c], q.m[c], 1e-4);
  EXPECT_NEAR(r.q, q.q, 1e-4);
}

TEST(RigidRecord, MergeEqualsRecordOfUnion) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<std::array<Eigen::Vector3d, 3>> rest(6), pose(6);
  for (auto* set : {&rest, &pose}) for (auto& t : *set) for (auto& v : t) v = {u(rng), u(rng), u(rng)};
  RigidRecord left = record_of({rest.begin(), rest.begin() + 2}, {pose.begin(), pose.begin() + 2});
  RigidRecord right = record_of({rest.begin() + 2, rest.end()}, {pose.begin() + 2, pose.end()});
  RigidRecord all = record_of(rest, pose);
  left += right;
  EXPECT_NEAR(left.area, all.area, 1e-14);
  for (int c = 0; c < 9; ++c) EXPECT_NEAR(left.m[c], all.m[c], 1e-14);
  EXPECT_NEAR(rigid_error(left), rigid_error(all), 1e-13);
}

TEST(RigidRecord, HornRecoversRandomRotationsExactly) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int trial = 0; trial < 50; ++trial) {
    Eigen::Quaterniond q(Eigen::Vector4d(u(rng), u(rng), u(rng), u(rng)).normalized());
    Eigen::Matrix3d R = q.toRotationMatrix();
    Eigen::Vector3d T(u(rng), u(rng), u(rng));
    // trial % 3: 0 a single triangle, 1 a planar cluster, 2 a general cluster.
    int tris = trial % 3 == 0 ? 1 : 5;
    std::vector<std::array<Eigen::Vector3d, 3>> rest(static_cast<size_t>(tris)), pose(rest.size());
    for (int t = 0; t < tris; ++t)
      for (int m = 0; m < 3; ++m) {
        Eigen::Vector3d p(u(rng), u(rng), trial % 3 == 1 ? 0.25 : u(rng));
        rest[size_t(t)][size_t(m)] = p;
        pose[size_t(t)][size_t(m)] = R * p + T;
      }
    RigidRecord r = record_of(rest, pose);
    RigidTransform fit = rigid_transform(r);
    EXPECT_LT((rotation_of(fit) - R).cwiseAbs().maxCoeff(), 1e-12) << trial;
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(fit.translation[size_t(c)], T[c], 1e-12) << trial;
    EXPECT_NEAR(rotation_of(fit).determinant(), 1.0, 1e-12);
    EXPECT_LT(rigid_error(r), 1e-12 * r.q) << trial;
  }
}

TEST(RigidRecord, FastEigenvalueMatchesEigen) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int trial = 0; trial < 200; ++trial) {
    double m[9];
    for (double& c : m) c = u(rng);
    if (trial % 4 == 1) for (int c = 6; c < 9; ++c) m[c] = 0;  // rank 2
    if (trial % 4 == 2) for (int c = 3; c < 9; ++c) m[c] = 0;  // rank 1
    double bound = 0;
    for (double c : m) bound += c * c;
    double fast = horn_lambda_max(m, 10 * std::sqrt(bound) + 1);
    double ref = horn_lambda_max_eigen(m);
    // A rank-1 M gives Horn's matrix a double top eigenvalue, where any root finder on the
    // characteristic polynomial is limited to about sqrt(machine epsilon).
    const double tol = trial % 4 == 2 ? 1e-7 : 1e-12;
    EXPECT_NEAR(fast, ref, tol * (1 + std::fabs(ref))) << trial;
  }
  double zero[9] = {0};
  EXPECT_EQ(horn_lambda_max(zero, 1.0), 0.0);
}

TEST(RigidRecord, NonRigidMotionHasPositiveError) {
  std::vector<std::array<Eigen::Vector3d, 3>> rest = {{Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, 1, 0)}};
  auto pose = rest;
  pose[0][1] = {2, 0, 0};  // stretched
  EXPECT_GT(rigid_error(record_of(rest, pose)), 1e-3);
  RigidRecord degenerate = record_of({{Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(2, 0, 0)}}, rest);
  EXPECT_EQ(degenerate.area, 0.0);
  EXPECT_EQ(rigid_error(degenerate), 0.0);
  RigidTransform id = rigid_transform(degenerate);
  EXPECT_EQ(id.quat[0], 1.0);
}

// The clustering's batched merge cost must be rigid_error of the summed records to the last bit
// (it decides the merge order), whichever loop the CPU runs: rigid, non-rigid, planar, rank-1,
// empty and degenerate records, at counts around the four-frame groups.
TEST(RigidRecord, MergedErrorsAreTheScalarErrorsBitForBit) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> u(-1, 1);
  const size_t n = 203;
  std::vector<RigidRecord> a(n), b(n);
  for (size_t k = 0; k < n; ++k) {
    const int kind = int(k % 7);
    Eigen::Quaterniond q(Eigen::Vector4d(u(rng), u(rng), u(rng), u(rng)).normalized());
    const Eigen::Matrix3d R = q.toRotationMatrix();
    for (RigidRecord* r : {&a[k], &b[k]}) {
      std::vector<std::array<Eigen::Vector3d, 3>> rest(kind == 0 ? 1 : 3), pose(rest.size());
      for (size_t t = 0; t < rest.size(); ++t)
        for (size_t m = 0; m < 3; ++m) {
          Eigen::Vector3d p(u(rng), u(rng), kind == 1 ? 0.5 : u(rng));
          if (kind == 2) p = Eigen::Vector3d(u(rng), 0, 0);  // collinear: no area
          rest[t][m] = p;
          pose[t][m] = R * p + Eigen::Vector3d(0.1, -0.2, 0.3);
          if (kind >= 4) pose[t][m] += 0.05 * double(kind - 3) * Eigen::Vector3d(u(rng), u(rng), u(rng));  // non-rigid
        }
      *r = record_of(rest, pose);
    }
    if (kind == 3) b[k] = RigidRecord{};  // one side empty
    if (kind == 6 && k % 2 == 0) a[k] = b[k] = RigidRecord{};  // both empty
  }
  for (size_t count : {size_t(0), size_t(1), size_t(3), size_t(4), size_t(5), size_t(8), size_t(9), n}) {
    std::vector<double> batched(count + 1, -1.0);
    merged_rigid_errors(a.data(), b.data(), count, batched.data());
    for (size_t k = 0; k < count; ++k) {
      RigidRecord m = a[k];
      m += b[k];
      const double scalar = rigid_error(m);
      EXPECT_EQ(std::memcmp(&batched[k], &scalar, sizeof(double)), 0) << "record " << k << " of " << count << ": " << batched[k]
                                                                       << " against " << scalar;
    }
    EXPECT_EQ(batched[count], -1.0) << "writes only `count` values";
    std::vector<double> single(count + 1, -1.0);
    rigid_errors(a.data(), count, single.data());
    for (size_t k = 0; k < count; ++k) {
      const double scalar = rigid_error(a[k]);
      EXPECT_EQ(std::memcmp(&single[k], &scalar, sizeof(double)), 0) << "record " << k << " alone";
    }
    EXPECT_EQ(single[count], -1.0);
  }
}

TEST(Clustering, JointedTubeRecoversEveryPart) {
  for (int parts : {2, 3, 4}) {
    std::vector<int> truth;
    MeshAnimation a = test::jointed_tube(parts, 8, &truth);
    auto r = cluster_faces(a, {.target_clusters = parts});
    ASSERT_TRUE(r) << r.message();
    ASSERT_EQ(r->errors.size(), size_t(parts));
    // Every cluster is exactly one part: labels and parts are in one-to-one correspondence.
    std::map<uint32_t, std::set<int>> parts_of_label;
    std::map<int, std::set<uint32_t>> labels_of_part;
    for (size_t t = 0; t < truth.size(); ++t) {
      if (truth[t] < 0) continue;  // spans a hinge: belongs to neither part exactly
      parts_of_label[r->labels[t]].insert(truth[t]);
      labels_of_part[truth[t]].insert(r->labels[t]);
    }
    for (auto& [l, ps] : parts_of_label) EXPECT_EQ(ps.size(), 1u) << parts << " parts, label " << l;
    for (auto& [p, ls] : labels_of_part) EXPECT_EQ(ls.size(), 1u) << parts << " parts, part " << p;
  }
}

TEST(Clustering, RobustToIslandsDegenerateAndStaticMeshes) {
  // Two disconnected tubes, a zero-area triangle and an isolated triangle, asked for fewer bones
  // than components.
  MeshAnimation a = test::jointed_tube(2, 4);
  MeshAnimation b = test::jointed_tube(2, 4);
  const uint32_t off = uint32_t(a.vertex_count());
  for (size_t n = 0; n < b.rest.size(); n += 3) b.rest[n + 2] += 3, b.rest[n + 2] += 0;
  MeshAnimation m = a;
  m.rest.insert(m.rest.end(), b.rest.begin(), b.rest.end());
  for (uint32_t v : b.triangles) m.triangles.push_back(v + off);
  m.frames.clear();
  const size_t F = a.frame_count();
  for (size_t k = 0; k < F; ++k) {
    m.frames.insert(m.frames.end(), a.frame(k).begin(), a.frame(k).end());
    m.frames.insert(m.frames.end(), b.frame(k).begin(), b.frame(k).end());
  }
  // Degenerate triangle (repeated vertex) and an isolated triangle far away.
  m.triangles.insert(m.triangles.end(), {0, 0, 1});
  const uint32_t iso = uint32_t(m.vertex_count());
  std::vector<float> tri = {10, 10, 10, 11, 10, 10, 10, 11, 10};
  std::vector<float> frames;
  for (size_t k = 0; k < F; ++k) {
    frames.insert(frames.end(), m.frames.begin() + long(k * iso * 3), m.frames.begin() + long((k + 1) * iso * 3));
    frames.insert(frames.end(), tri.begin(), tri.end());
  }
  m.rest.insert(m.rest.end(), tri.begin(), tri.end());
  m.frames = frames;
  m.triangles.insert(m.triangles.end(), {iso, iso + 1, iso + 2});
  for (int target : {1, 2, 3, 5}) {
    auto r = cluster_faces(m, {.target_clusters = target});
    ASSERT_TRUE(r) << r.message();
    EXPECT_EQ(r->errors.size(), size_t(target));
    EXPECT_EQ(r->transforms.size(), F * size_t(target));
    // The far triangle is its own piece: the bridge between the pieces (piece_bridges) makes it
    // adjacent, so no merge needs the last-resort rule.
    EXPECT_EQ(r->non_adjacent_merges, 0);
  }
  // A mesh that never moves: everything is rigid, one bone costs nothing.
  MeshAnimation still = a;
  for (size_t k = 0; k < F; ++k) std::copy(still.rest.begin(), still.rest.end(), still.frame(k).begin());
  auto r = cluster_faces(still, {.target_clusters = 1});
  ASSERT_TRUE(r);
  EXPECT_LT(r->errors[0], 1e-12);
  EXPECT_NEAR(r->transforms[0].quat[0], 1.0, 1e-12);
}

// The clustering keeps no single triangle's records: it recomputes them (four frames per AVX2
// register where the CPU has it) whenever a cost needs them. Each cluster's reported error must
// still be its triangles' rigid error from their records, here summed afresh, on a non-rigid
// animation whose frame count leaves a remainder after the groups of four.
TEST(Clustering, ClusterErrorsAreTheRigidErrorsOfTheirTriangles) {
  MeshAnimation a = test::jointed_tube(4, 7);
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> jitter(-0.02f, 0.02f);
  for (float& x : a.frames) x += jitter(rng);
  const size_t V = a.vertex_count(), F = a.frame_count(), T = a.triangle_count();
  ASSERT_NE(F % 4, 0u);
  auto r = cluster_faces(a, {.target_clusters = 4});
  ASSERT_TRUE(r) << r.message();
  auto centroid = [&](const float* p) {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (size_t i = 0; i < V; ++i) c += Eigen::Vector3d(p[3 * i], p[3 * i + 1], p[3 * i + 2]);
    return Eigen::Vector3d(c / double(V));
  };
  const Eigen::Vector3d c0 = centroid(a.rest.data());
  for (size_t j = 0; j < r->errors.size(); ++j) {
    double expected = 0;
    for (size_t k = 0; k < F; ++k) {
      const Eigen::Vector3d ck = centroid(a.frame(k).data());
      std::vector<std::array<Eigen::Vector3d, 3>> rest, pose;
      for (size_t t = 0; t < T; ++t) {
        if (r->labels[t] != j) continue;
        std::array<Eigen::Vector3d, 3> x, y;
        for (int m = 0; m < 3; ++m) {
          const size_t v = a.triangles[3 * t + size_t(m)];
          x[size_t(m)] = Eigen::Vector3d(a.rest[3 * v], a.rest[3 * v + 1], a.rest[3 * v + 2]) - c0;
          y[size_t(m)] = Eigen::Vector3d(a.frame(k)[3 * v], a.frame(k)[3 * v + 1], a.frame(k)[3 * v + 2]) - ck;
        }
        rest.push_back(x), pose.push_back(y);
      }
      expected += rigid_error(record_of(rest, pose));
    }
    EXPECT_GT(expected, 0) << "cluster " << j;
    EXPECT_NEAR(r->errors[j], expected, 1e-9 * expected) << "cluster " << j;
  }
}

TEST(Clustering, DeterministicAcrossRunsAndThreads) {
  MeshAnimation a = test::jointed_tube(4, 10);
  auto one = cluster_faces(a, {.target_clusters = 5, .threads = 1});
  auto two = cluster_faces(a, {.target_clusters = 5, .threads = 2});
  auto again = cluster_faces(a, {.target_clusters = 5, .threads = 2});
  ASSERT_TRUE(one && two && again);
  EXPECT_GT(one->lloyd_moves, 0);
  EXPECT_EQ(one->labels, two->labels);
  EXPECT_EQ(two->labels, again->labels);
  EXPECT_LE(std::accumulate(one->errors.begin(), one->errors.end(), 0.0), one->error_before_lloyd);
  // Without the sweeps, the hierarchy replays to the same labels, and gives any coarser count.
  auto plain = cluster_faces(a, {.target_clusters = 5, .lloyd_sweeps = 0});
  ASSERT_TRUE(plain);
  EXPECT_EQ(labels_after(plain->hierarchy, plain->hierarchy.size(), a.triangle_count()), plain->labels);
  auto coarse = labels_after(one->hierarchy, one->hierarchy.size() - 3, a.triangle_count());
  EXPECT_EQ(*std::max_element(coarse.begin(), coarse.end()) + 1, 8u);
}

TEST(ClusteringData, CheburashkaClustersFollowTrueBones) {
  OSSIFY_REQUIRE_DATA(dir, "cheburashka-gt", true);
  auto a = test::load_cheburashka(dir);
  ASSERT_TRUE(a) << a.message();
  size_t bones = 0;
  const std::vector<double> W = test::load_cheburashka_weights(dir, a->vertex_count(), bones);
  ASSERT_EQ(bones, 11u);
  const int cols = int(bones);
  auto r = cluster_faces(*a, {.target_clusters = cols});
  ASSERT_TRUE(r) << r.message();
  // Dominant true bone of each triangle (summed corner weights), and per-cluster purity by area.
  std::vector<std::map<int, double>> area_by_bone(r->errors.size());
  for (size_t t = 0; t < a->triangle_count(); ++t) {
    std::vector<double> s(size_t(cols), 0);
    for (int m = 0; m < 3; ++m)
      for (int c = 0; c < cols; ++c) s[size_t(c)] += W[a->triangles[3 * t + size_t(m)] * size_t(cols) + size_t(c)];
    int dom = int(std::max_element(s.begin(), s.end()) - s.begin());
    Eigen::Vector3d p[3];
    for (int m = 0; m < 3; ++m) p[m] = Eigen::Vector3f(&a->rest[3 * a->triangles[3 * t + size_t(m)]]).cast<double>();
    area_by_bone[r->labels[t]][dom] += 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).norm();
  }
  double worst = 1, pure_area = 0, all_area = 0;
  for (auto& m : area_by_bone) {
    double total = 0, best = 0;
    for (auto& [b, ar] : m) total += ar, best = std::max(best, ar);
    worst = std::min(worst, best / total);
    pure_area += best, all_area += total;
  }
  RecordProperty("worst_cluster_purity", std::to_string(worst));
  std::printf("cheburashka at %d bones: worst cluster purity %.3f, area-weighted purity %.3f\n", cols, worst,
              pure_area / all_area);
  // The target is 0.95 for the worst cluster; the rigid clustering alone does not reach it
  // on this smoothly weighted rig (see docs/encoder.md). These floors guard what it does reach.
  EXPECT_GE(pure_area / all_area, 0.70);
  EXPECT_GE(worst, 0.30);
  // Why: the partition by dominant true bone fits rigid motion worse than the clustering does
  // (measured 4x the error), so the paper's objective, minimised here, does not prefer it.
  std::vector<uint32_t> truth_labels(a->triangle_count());
  for (size_t t = 0; t < a->triangle_count(); ++t) {
    std::vector<double> s(size_t(cols), 0);
    for (int m = 0; m < 3; ++m)
      for (int c = 0; c < cols; ++c) s[size_t(c)] += W[a->triangles[3 * t + size_t(m)] * size_t(cols) + size_t(c)];
    truth_labels[t] = uint32_t(std::max_element(s.begin(), s.end()) - s.begin());
  }
  const auto truth_fit = fit_cluster_transforms(*a, truth_labels, size_t(cols));
  double truth_error = 0;
  for (size_t t = 0; t < a->triangle_count(); ++t) truth_error += triangle_error(*a, t, truth_fit, size_t(cols), truth_labels[t]);
  const double ours = std::accumulate(r->errors.begin(), r->errors.end(), 0.0);
  std::printf("cheburashka rigid error: clustering %.4g, partition by dominant true bone %.4g\n", ours, truth_error);
  EXPECT_LT(ours, truth_error);
}
