// The runtime's animation jobs (animation_jobs.h) against closed forms: sampling stays inside its
// clip, a blend of rotations about one axis is the rotation by the blended half-angles' direction,
// and local-to-model gives back the rig's stored global tracks.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "ossify/formats/rig_pose.h"
#include "ossify/runtime/animation_jobs.h"
#include "rig_fixture.h"

namespace ossify {
namespace {

using runtime::BlendingJob;
using runtime::BlendLayer;
using runtime::ClipLibrary;
using runtime::LocalToModelJob;
using runtime::PlaybackMode;
using runtime::SamplingJob;

// A local pose of J bones, each rotated about z by angles[j] and translated by (j, 2j, 3j)·scale.
struct Pose {
  std::vector<float> rotations, translations;
  Pose(const std::vector<float>& angles, float scale) {
    for (size_t j = 0; j < angles.size(); ++j) {
      rotations.insert(rotations.end(), {0, 0, std::sin(angles[j] / 2), std::cos(angles[j] / 2)});
      translations.insert(translations.end(), {float(j) * scale, 2 * float(j) * scale, 3 * float(j) * scale});
    }
  }
};

TEST(BlendingJob, RotationsAboutOneAxisBlendToTheirClosedForm) {
  const std::vector<float> a = {0.2f, -1.0f, 2.5f}, b = {1.4f, 0.6f, -2.9f};  // the last pair is > π apart
  const Pose pa(a, 1.0f), pb(b, 3.0f);
  for (float w : {0.0f, 0.25f, 0.5f, 0.9f, 1.0f}) {
    const BlendLayer layers[] = {{pa.rotations, pa.translations, w}, {pb.rotations, pb.translations, 1 - w}};
    std::vector<float> r(12), t(9);
    ASSERT_TRUE((BlendingJob{layers, r, t}.Run()));
    for (size_t j = 0; j < a.size(); ++j) {
      // nlerp: the normalised weighted sum of the two unit quaternions (on the first one's side).
      float s = std::sin(b[j] / 2), c = std::cos(b[j] / 2);
      if (std::cos(a[j] / 2) * c + std::sin(a[j] / 2) * s < 0) s = -s, c = -c;
      const float half = std::atan2(w * std::sin(a[j] / 2) + (1 - w) * s, w * std::cos(a[j] / 2) + (1 - w) * c);
      EXPECT_NEAR(r[4 * j + 2], std::sin(half), 1e-5f) << "w " << w << " bone " << j;
      EXPECT_NEAR(r[4 * j + 3], std::cos(half), 1e-5f) << "w " << w << " bone " << j;
      EXPECT_NEAR(r[4 * j], 0.0f, 1e-6f);
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(t[3 * j + size_t(k)], float(k + 1) * float(j) * (w + 3 * (1 - w)), 1e-5f);
    }
  }
  // Equal weights of rotations by α and β about one axis (less than π apart) give exactly (α + β) / 2.
  const BlendLayer half[] = {{pa.rotations, pa.translations, 2.0f}, {pb.rotations, pb.translations, 2.0f}};
  std::vector<float> r(12), t(9);
  ASSERT_TRUE((BlendingJob{half, r, t}.Run()));
  for (size_t j = 0; j < 2; ++j) EXPECT_NEAR(2 * std::atan2(r[4 * j + 2], r[4 * j + 3]), (a[j] + b[j]) / 2, 1e-5f);
}

TEST(BlendingJob, ValidateRefusesWhatItCannotBlend) {
  const Pose p({0.1f, 0.2f}, 1.0f);
  std::vector<float> r(8), t(6), short_r(4);
  EXPECT_FALSE((BlendingJob{{}, r, t}.Validate()));
  const BlendLayer zero[] = {{p.rotations, p.translations, 0.0f}};
  EXPECT_FALSE((BlendingJob{zero, r, t}.Validate()));
  const BlendLayer negative[] = {{p.rotations, p.translations, -1.0f}, {p.rotations, p.translations, 2.0f}};
  EXPECT_FALSE((BlendingJob{negative, r, t}.Validate()));
  const BlendLayer ok[] = {{p.rotations, p.translations, 1.0f}};
  EXPECT_FALSE((BlendingJob{ok, short_r, t}.Run()));
  EXPECT_TRUE((BlendingJob{ok, r, t}.Run()));
}

TEST(SamplingJob, EachClipPlaysItsOwnFramesAndNeverCrossesIntoTheNext) {
  const Rig rig = test::two_clip_rig(12, 4, 6);
  const ClipLibrary clips(rig);
  ASSERT_EQ(clips.clip_count(), 2u);
  EXPECT_EQ(clips.find("bend"), &clips.clip(1));
  EXPECT_EQ(clips.find("0"), &clips.clip(0));
  EXPECT_EQ(clips.find("run"), nullptr);
  const size_t J = rig.bone_count();
  std::vector<float> r(4 * J), t(3 * J), mr(4 * J), mt(3 * J);
  for (size_t c = 0; c < 2; ++c) {
    const Clip& clip = rig.clips[c];
    for (size_t k = 0; k < clip.frame_count; ++k) {
      // At a stored frame the sample, composed to model space, is that frame of this clip.
      ASSERT_TRUE((SamplingJob{&clips.clip(c), double(k) / clip.fps, PlaybackMode::kClamp, r, t}.Run()));
      ASSERT_TRUE((LocalToModelJob{rig.parents, rig.joints, r, t, mr, mt, {}}.Run()));
      const size_t g = clip.first_frame + k;
      for (size_t n = 0; n < 4 * J; ++n) {
        const float sign = rig.rotations[4 * g * J + 4 * (n / 4) + 3] * mr[4 * (n / 4) + 3] < 0 ? -1.0f : 1.0f;
        EXPECT_NEAR(sign * mr[n], rig.rotations[4 * g * J + n], 1e-5f) << "clip " << c << " frame " << k;
      }
      for (size_t n = 0; n < 3 * J; ++n) EXPECT_NEAR(mt[n], rig.translations[3 * g * J + n], 1e-5f);
    }
    // Past the end, clamped: the clip's last frame, not the next clip's first.
    std::vector<float> last_r(4 * J), last_t(3 * J);
    ASSERT_TRUE((SamplingJob{&clips.clip(c), double(clip.frame_count - 1) / clip.fps, PlaybackMode::kClamp, last_r, last_t}.Run()));
    ASSERT_TRUE((SamplingJob{&clips.clip(c), 100.0, PlaybackMode::kClamp, r, t}.Run()));
    EXPECT_EQ(r, last_r);
    EXPECT_EQ(t, last_t);
  }
  // Looping wraps within the clip: its duration later is its start.
  std::vector<float> r0(4 * J), t0(3 * J);
  ASSERT_TRUE((SamplingJob{&clips.clip(1), 0.1, PlaybackMode::kLoop, r0, t0}.Run()));
  ASSERT_TRUE((SamplingJob{&clips.clip(1), 0.1 + clips.clip(1).duration(), PlaybackMode::kLoop, r, t}.Run()));
  for (size_t n = 0; n < r.size(); ++n) EXPECT_NEAR(r[n], r0[n], 1e-5f);
}

TEST(SamplingJob, ValidateRefusesAMissingClipAndWrongSpans) {
  const Rig rig = test::two_clip_rig(12, 4, 6);
  const ClipLibrary clips(rig);
  std::vector<float> r(16), t(12), wrong(15);
  EXPECT_FALSE((SamplingJob{nullptr, 0, PlaybackMode::kClamp, r, t}.Validate()));
  EXPECT_FALSE((SamplingJob{&clips.clip(0), 0, PlaybackMode::kClamp, wrong, t}.Validate()));
  EXPECT_FALSE((SamplingJob{&clips.clip(0), 0, PlaybackMode::kClamp, r, std::span<float>(t).first(9)}.Validate()));
  EXPECT_TRUE((SamplingJob{&clips.clip(0), 0, PlaybackMode::kClamp, r, t}.Validate()));
}

TEST(LocalToModelJob, MatchesTheHierarchyAndFillsThePalette) {
  const Rig rig = test::chain_rig(12, 4, 3);
  const size_t J = rig.bone_count();
  std::vector<float> lr(4 * J), lt(3 * J), mr(4 * J), mt(3 * J);
  global_to_local<float>(rig.parents, rig.joints, std::span(&rig.rotations[4 * J], 4 * J), std::span(&rig.translations[3 * J], 3 * J),
                         lr, lt);
  std::vector<runtime::Matrix3x4> palette(J);
  ASSERT_TRUE((LocalToModelJob{rig.parents, rig.joints, lr, lt, mr, mt, palette}.Run()));
  for (size_t j = 0; j < J; ++j) {
    const runtime::Matrix3x4 expected = runtime::palette_matrix(&rig.rotations[4 * (J + j)], &rig.translations[3 * (J + j)]);
    for (int n = 0; n < 12; ++n) EXPECT_NEAR(palette[j].m[n], expected.m[n], 1e-5f) << "bone " << j;
  }
  std::vector<runtime::Matrix3x4> short_palette(J - 1);
  EXPECT_FALSE((LocalToModelJob{rig.parents, rig.joints, lr, lt, mr, mt, short_palette}.Validate()));
  std::vector<int32_t> bad_parents = rig.parents;
  bad_parents[1] = 2;
  EXPECT_FALSE((LocalToModelJob{bad_parents, rig.joints, lr, lt, mr, mt, palette}.Validate()));
}

}  // namespace
}  // namespace ossify
