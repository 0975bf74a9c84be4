// affine_bound_squared_errors: what any bone motion can reach with a skin held (affine_bound.h).
#include <gtest/gtest.h>

#include <cmath>
#include <numeric>
#include <random>
#include <string>

#include "ossify/encoder/affine_bound.h"
#include "ossify/encoder/encode.h"
#include "ossify/encoder/face_clustering.h"
#include "ossify/encoder/refinement.h"
#include "ossify/encoder/skin_weights.h"
#include "ossify/formats/load_animation.h"
#include "ossify/formats/rig_pose.h"
#include "ossify/formats/rig_reconstruction.h"
#include "synthetic.h"
#include "test_support.h"

using namespace ossify;
using namespace ossify::encoder;

namespace {

double total(const std::vector<double>& v) { return std::accumulate(v.begin(), v.end(), 0.0); }

// erms (DESIGN.md §4) of a squared error summed over `frames` frames of `a`.
double erms_of(const MeshAnimation& a, double squared, size_t frames) {
  return 1000.0 * std::sqrt(squared / (3.0 * double(frames) * double(a.vertex_count()))) / bounding_box_diagonal(a.rest);
}

}  // namespace

// On a jointed tube with the skin its encode found: the bound is at or below the rigid fit of
// every frame, and an animation made by affine maps through that very skin (random 3x4 maps per
// bone and frame) is reproduced to rounding, which no rigid fit could do.
TEST(AffineBound, IsBelowTheRigidFitAndExactOnAffineMotion) {
  const MeshAnimation a = test::jointed_tube(5, 12);
  const size_t J = 5;
  EncodeOptions o;
  o.bones = int(J);
  auto r = encode(a, o);
  ASSERT_TRUE(r) << r.message();
  SkinWeights skin;
  skin.bones = r->rig.skin_bones;
  skin.weights.assign(r->rig.skin_weights.begin(), r->rig.skin_weights.end());
  auto bound = affine_bound_squared_errors(a, skin, J);
  auto rigid = fit_transforms(a, skin, J);
  ASSERT_TRUE(bound && rigid);
  ASSERT_EQ(bound->size(), a.frame_count());
  EXPECT_LE(total(*bound), rigid->squared_error.back() * (1 + 1e-9));
  MeshAnimation affine = a;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  const size_t V = a.vertex_count();
  for (size_t k = 0; k < a.frame_count(); ++k) {
    std::vector<double> maps(12 * J);
    for (double& m : maps) m = u(rng);
    for (size_t i = 0; i < V; ++i)
      for (int c = 0; c < 3; ++c) {
        double p = 0;
        for (size_t s = 0; s < 4; ++s) {
          const double* m = &maps[12 * skin.bones[4 * i + s] + 4 * size_t(c)];
          p += skin.weights[4 * i + s] * (m[0] * a.rest[3 * i] + m[1] * a.rest[3 * i + 1] + m[2] * a.rest[3 * i + 2] + m[3]);
        }
        affine.frames[(k * V + i) * 3 + size_t(c)] = float(p);
      }
  }
  auto exact = affine_bound_squared_errors(affine, skin, J);
  auto rigid_on_affine = fit_transforms(affine, skin, J);
  ASSERT_TRUE(exact && rigid_on_affine);
  const double e = erms_of(affine, total(*exact), affine.frame_count());
  std::printf("affine motion through the skin: bound erms %.2e, rigid fit %.3f\n", e,
              erms_of(affine, rigid_on_affine->squared_error.back(), affine.frame_count()));
  EXPECT_LT(e, 1e-3) << "float positions: rounding only";
  EXPECT_GT(erms_of(affine, rigid_on_affine->squared_error.back(), affine.frame_count()), 100 * e);
  // A skin that names a bone past the count is refused.
  EXPECT_FALSE(affine_bound_squared_errors(a, skin, 1));
}

// Rigid motion made through a blended skin (random rotations and translations per bone and frame,
// every vertex of a jointed tube shared evenly by two bones) can be fitted exactly. Where bones share vertices the
// sweeps, one bone at a time, crawl towards it; the Newton steps, every bone at once, reach it.
TEST(TransformFit, NewtonStepsRecoverRigidMotionTheSkinCarries) {
  const MeshAnimation tube = test::jointed_tube(5, 12);
  const size_t J = 5, V = tube.vertex_count();
  EncodeOptions o;
  o.bones = int(J);
  auto r = encode(tube, o);
  ASSERT_TRUE(r) << r.message();
  // Every vertex shared evenly between its heaviest bone and the next one along the tube.
  SkinWeights skin;
  skin.bones.assign(4 * V, 0);
  skin.weights.assign(4 * V, 0.0);
  for (size_t i = 0; i < V; ++i) {
    const uint16_t j = r->rig.skin_bones[4 * i];
    skin.bones[4 * i] = j, skin.bones[4 * i + 1] = uint16_t(size_t(j) + 1 < J ? j + 1 : j - 1);
    skin.weights[4 * i] = skin.weights[4 * i + 1] = 0.5;
  }
  MeshAnimation a = tube;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  for (size_t k = 0; k < a.frame_count(); ++k) {
    std::vector<RigidTransform> t(J);
    for (RigidTransform& x : t) {
      double q[4] = {1, 0.4 * u(rng), 0.4 * u(rng), 0.4 * u(rng)};
      const double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
      for (int c = 0; c < 4; ++c) x.quat[size_t(c)] = q[c] / n;
      for (int c = 0; c < 3; ++c) x.translation[size_t(c)] = 0.1 * u(rng);
    }
    for (size_t i = 0; i < V; ++i) {
      double p[3] = {0, 0, 0};
      for (size_t s = 0; s < 4; ++s) {
        const double w = skin.weights[4 * i + s];
        if (!(w > 0)) continue;
        const RigidTransform& x = t[skin.bones[4 * i + s]];
        const double v[3] = {a.rest[3 * i], a.rest[3 * i + 1], a.rest[3 * i + 2]};
        double out[3];
        quat_rotate(QuatT<double>{x.quat[1], x.quat[2], x.quat[3], x.quat[0]}, v, out);
        for (int c = 0; c < 3; ++c) p[c] += w * (out[c] + x.translation[size_t(c)]);
      }
      for (int c = 0; c < 3; ++c) a.frames[(k * V + i) * 3 + size_t(c)] = float(p[c]);
    }
  }
  auto sweeps_only = fit_transforms(a, skin, J, 10, 1e-6, 0, 0);
  auto with_newton = fit_transforms(a, skin, J);
  ASSERT_TRUE(sweeps_only && with_newton);
  const double start = with_newton->squared_error.front();
  const double e_sweeps = erms_of(a, sweeps_only->squared_error.back(), a.frame_count());
  const double e_newton = erms_of(a, with_newton->squared_error.back(), a.frame_count());
  std::printf("rigid motion through a blended skin: start erms %.3f, 10 sweeps %.4f, with the Newton steps %.2e (%d steps)\n",
              erms_of(a, start, a.frame_count()), e_sweeps, e_newton, with_newton->newton_steps);
  EXPECT_LT(e_newton, 1e-3) << "float positions: rounding only";
  EXPECT_GT(e_sweeps, 10 * e_newton);
  EXPECT_GT(with_newton->newton_steps, 0);
  // Never above the sweeps' own end.
  EXPECT_LE(with_newton->squared_error.back(), with_newton->squared_error[with_newton->squared_error.size() - 2]);
}

// Issue 27's add-clip floor asks the skin encoded on the Fox's Survey and Walk to carry Run within
// twice Run's erms in the rig fitted on all three (encoded here too; its float rig). The bound says
// how far any motion of that skin can go: no transform fit, rigid or even affine, can meet the
// floor with that skin when the bound is above it. Measured 2026-12-25: bound 0.051, floor 2 x
// 0.020; add-clip's own fit is at 0.37.
TEST(AffineBound, TheFoxSurveyAndWalkSkinCannotCarryRunToTheFloor) {
  LoadOptions lo;
  lo.weld = true;
  const std::string fox = std::string(OSSIFY_SOURCE_DIR) + "/samples/data/Fox.glb";
  auto both = load_clips({fox}, lo, {"Survey", "Walk"});
  auto run = load_clips({fox}, lo, {"Run"});
  ASSERT_TRUE(both && run) << (both ? run.message() : both.message());
  EncodeOptions o;
  o.bones = 24;
  auto r = encode(*both, o);
  ASSERT_TRUE(r) << r.message();
  SkinWeights skin;
  skin.bones = r->rig.skin_bones;
  skin.weights.assign(r->rig.skin_weights.begin(), r->rig.skin_weights.end());
  auto bound = affine_bound_squared_errors(*run, skin, 24);
  auto rigid = fit_transforms(*run, skin, 24, 100, 1e-6);
  ASSERT_TRUE(bound && rigid);
  const double b = erms_of(*run, total(*bound), run->frame_count());
  const double f = erms_of(*run, rigid->squared_error.back(), run->frame_count());
  auto all = load_clips({fox}, lo, {"all"});
  ASSERT_TRUE(all) << all.message();
  auto joint = encode(*all, o);
  ASSERT_TRUE(joint) << joint.message();
  auto per_clip = clip_errors(joint->rig, *all);
  ASSERT_TRUE(per_clip) << per_clip.message();
  ASSERT_EQ(per_clip->size(), 3u);
  const double floor = 2 * (*per_clip)[2].erms;
  std::printf("Fox Run with the Survey + Walk skin: affine bound erms %.4f, rigid fit %.4f; floor %.4f (twice Run's %.4f in the three-clip rig)\n",
              b, f, floor, (*per_clip)[2].erms);
  EXPECT_LE(b, f);
  EXPECT_GT(b, floor);
}
