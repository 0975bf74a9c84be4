#include <cmath>

#include "ossify/encoder/encode.h"
#include "ossify/formats/metrics.h"
#include "ossify/runtime/player.h"
#include "ossify/runtime/skinning_job.h"
#include "synthetic.h"
#include "test_support.h"

using namespace ossify;

namespace {

Rig encoded_tube(MeshAnimation& a) {
  a = test::jointed_tube(3, 6);
  encoder::EncodeOptions o;
  o.bones = 3;
  auto r = encoder::encode(a, o);
  EXPECT_TRUE(r) << r.message();
  return r ? r->rig : Rig{};
}

}  // namespace

TEST(Runtime, PlayerAndCpuSkinningReproduceTheEncodedFrames) {
  MeshAnimation a;
  Rig rig = encoded_tube(a);
  ASSERT_EQ(rig.frame_count(), a.frame_count());
  runtime::Player player(rig);
  std::vector<runtime::Matrix3x4> palette(rig.bone_count());
  std::vector<float> out(rig.rest_positions.size());
  runtime::SkinningJob job{palette, rig.rest_positions, rig.skin_bones, rig.skin_weights, out};
  ASSERT_TRUE(job.Validate());
  ErrorAccumulator acc(rig.vertex_count(), bounding_box_diagonal(rig.rest_positions));
  for (size_t k = 0; k < rig.frame_count(); ++k) {
    ASSERT_TRUE(player.sample(double(k) / rig.fps, runtime::PlaybackMode::kClamp, palette));
    ASSERT_TRUE(job.Run());
    acc.add_frame(a.frame(k), out);
  }
  EXPECT_LT(acc.result().erms, 1e-2);
  EXPECT_EQ(acc.result().frames, a.frame_count());
}

TEST(Runtime, HalfwaySampleInterpolatesTranslationAndRotation) {
  MeshAnimation a;
  Rig rig = encoded_tube(a);
  runtime::Player player(rig);
  const size_t J = rig.bone_count();
  std::vector<runtime::Matrix3x4> p0(J), p1(J), half(J);
  ASSERT_TRUE(player.sample(1.0 / rig.fps, runtime::PlaybackMode::kClamp, p0));
  ASSERT_TRUE(player.sample(2.0 / rig.fps, runtime::PlaybackMode::kClamp, p1));
  ASSERT_TRUE(player.sample(1.5 / rig.fps, runtime::PlaybackMode::kClamp, half));
  for (size_t j = 0; j < J; ++j) {
    for (int r = 0; r < 3; ++r) EXPECT_NEAR(half[j].m[4 * r + 3], 0.5f * (p0[j].m[4 * r + 3] + p1[j].m[4 * r + 3]), 1e-5f);
    // The halfway rotation is orthonormal (nlerp renormalises).
    for (int r = 0; r < 3; ++r) {
      float n = 0;
      for (int c = 0; c < 3; ++c) n += half[j].m[4 * r + c] * half[j].m[4 * r + c];
      EXPECT_NEAR(n, 1.0f, 1e-5f);
    }
  }
  // Clamp and loop agree inside the clip; a wrong palette size is refused.
  std::vector<runtime::Matrix3x4> looped(J);
  ASSERT_TRUE(player.sample(1.5 / rig.fps + player.duration(), runtime::PlaybackMode::kLoop, looped));
  for (size_t j = 0; j < J; ++j)
    for (int c = 0; c < 12; ++c) EXPECT_NEAR(looped[j].m[c], half[j].m[c], 1e-4f);
  std::vector<runtime::Matrix3x4> small(J - 1);
  EXPECT_FALSE(player.sample(0, runtime::PlaybackMode::kClamp, small));
}

TEST(Runtime, SkinningJobRejectsInconsistentSpans) {
  std::vector<runtime::Matrix3x4> palette(1, runtime::Matrix3x4{{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0}});
  std::vector<float> rest = {1, 2, 3}, w = {1, 0, 0, 0}, out(3);
  std::vector<uint16_t> b = {0, 0, 0, 0};
  runtime::SkinningJob job{palette, rest, b, w, out};
  EXPECT_TRUE(job.Run());
  EXPECT_EQ(out, rest);
  b[0] = 1;  // out of the palette
  EXPECT_FALSE(job.Validate());
  std::vector<float> short_out(2);
  runtime::SkinningJob bad{palette, rest, {}, w, short_out};
  EXPECT_FALSE(bad.Run());
}

TEST(Metrics, KnownOffsetGivesKnownFigures) {
  // Two frames of 4 vertices, every reconstructed vertex off by (0.3, 0.4, 0) = 0.5.
  std::vector<float> rest = {0, 0, 0, 2, 0, 0, 0, 2, 0, 0, 0, 2};  // diagonal 2·sqrt(3)
  ErrorAccumulator acc(4, bounding_box_diagonal(rest));
  std::vector<float> recon = rest;
  for (size_t i = 0; i < 4; ++i) recon[3 * i] += 0.3f, recon[3 * i + 1] += 0.4f;
  acc.add_frame(rest, recon);
  acc.add_frame(rest, recon);
  ErrorMetrics m = acc.result();
  EXPECT_NEAR(m.rms, 0.5, 1e-6);
  EXPECT_NEAR(m.max_err, 0.5, 1e-6);
  // ‖A − A′‖_F = 0.5·sqrt(8); erms = 1000 · that / (sqrt(3·2·4) · 2·sqrt(3)).
  EXPECT_NEAR(m.erms, 1000.0 * 0.5 * std::sqrt(8.0) / (std::sqrt(24.0) * 2 * std::sqrt(3.0)), 1e-3);
  // ‖A − E(A)‖_F: centroid (0.5, 0.5, 0.5); per frame Σ|v − c|² = 0.75 + 3·(2.25+0.25+0.25) = 9.
  EXPECT_NEAR(m.kg, 100.0 * 0.5 * std::sqrt(8.0) / std::sqrt(18.0), 1e-4);
  SizeMetrics s = size_metrics(1000, 10, 100, 50);
  EXPECT_EQ(s.raw_bytes, 12u * 10 * 100 + 12 * 50);
  EXPECT_NEAR(s.ratio, 12.6, 1e-12);
  EXPECT_NEAR(s.bpvf, 8.0, 1e-12);
}
