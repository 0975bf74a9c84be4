// A character: one mesh, skin and skeleton with several clips. Joining inputs into clips, the
// rig file's clip table, adding clips to a finished file, and the glTF export of every clip.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "golden_rig_v6.h"
#include "golden_rig_v8.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/gltf_bake.h"
#include "ossify/formats/gltf_export.h"
#include "ossify/formats/load_animation.h"
#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/rig_file.h"
#include "ossify/formats/rig_reconstruction.h"
#include "ossify/formats/skin_unorm16.h"
#include "rig_bytes.h"
#include "rig_fixture.h"
#include "test_support.h"

namespace ossify {
namespace {

// The frames a rig plays (reconstruct_frame), as a MeshAnimation named `name`.
MeshAnimation played(const Rig& rig, const std::string& name, size_t first = 0, size_t count = SIZE_MAX) {
  MeshAnimation a;
  a.rest = rig.rest_positions;
  a.triangles = rig.triangles;
  a.name = name;
  a.fps = rig.fps;
  count = std::min(count, rig.frame_count() - first);
  a.frames.resize(count * a.rest.size());
  for (size_t k = 0; k < count; ++k) reconstruct_frame(rig, first + k, std::span<float>(a.frames).subspan(k * a.rest.size(), a.rest.size()));
  return a;
}

// `rig` with only its clip `c` (frames and tracks), as a one-clip rig.
Rig only_clip(const Rig& rig, size_t c) {
  Rig out = rig;
  const Clip clip = rig.clip_list()[c];
  const size_t J = rig.bone_count();
  out.rotations.assign(rig.rotations.begin() + std::ptrdiff_t(4 * clip.first_frame * J),
                       rig.rotations.begin() + std::ptrdiff_t(4 * (clip.first_frame + clip.frame_count) * J));
  out.translations.assign(rig.translations.begin() + std::ptrdiff_t(3 * clip.first_frame * J),
                          rig.translations.begin() + std::ptrdiff_t(3 * (clip.first_frame + clip.frame_count) * J));
  out.clips = {Clip{clip.name, clip.fps, 0, clip.frame_count}};
  out.fps = clip.fps;
  return out;
}

TEST(JoinClips, EachPartBecomesAClipOverTheFirstRestMesh) {
  const Rig rig = test::two_clip_rig(12, 4, 6);
  MeshAnimation a = played(rig, "wave", 0, 6), b = played(rig, "bend", 6, 6);
  b.fps = 30;
  // The second part's triangles in another order and rotation are the same triangles.
  const size_t T = b.triangles.size() / 3;
  for (size_t t = 0; t < T / 2; ++t) std::swap_ranges(&b.triangles[3 * t], &b.triangles[3 * t + 3], &b.triangles[3 * (T - 1 - t)]);
  std::rotate(b.triangles.begin(), b.triangles.begin() + 1, b.triangles.begin() + 3);
  for (float& v : b.rest) v += 1.0f;  // only the first part's rest counts
  auto joined = join_clips({a, b});
  ASSERT_TRUE(joined) << joined.message();
  ASSERT_EQ(joined->frame_count(), 12u);
  EXPECT_EQ(joined->rest, a.rest);
  ASSERT_EQ(joined->clips.size(), 2u);
  EXPECT_EQ(joined->clips[1].name, "bend");
  EXPECT_EQ(joined->clips[1].first_frame, 6u);
  EXPECT_EQ(joined->clips[1].fps, 30.0f);
  EXPECT_TRUE(check_clips(joined->clips, joined->frame_count()));

  MeshAnimation fewer = b;
  fewer.rest.resize(fewer.rest.size() - 3);
  fewer.frames.resize(fewer.rest.size() * 6);
  fewer.name = "short";
  auto r = join_clips({a, fewer});
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("short"), std::string::npos) << r.message();
  MeshAnimation other = b;
  other.name = "flipped";
  std::swap(other.triangles[0], other.triangles[1]);  // a triangle of the other winding
  r = join_clips({a, other});
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("flipped"), std::string::npos) << r.message();
}

// load_clips: --clip all takes every animation of a glTF, each a clip named after it; several
// inputs give a clip each; --weld welds once over every clip.
TEST(LoadClips, ClipAllAndSeveralInputs) {
  test::ScratchDir dir;
  ASSERT_TRUE(write_gltf(dir / "two.glb", test::two_clip_rig(12, 4, 6)));
  LoadOptions o;
  o.fps = 24;
  auto all = load_clips({dir / "two.glb"}, o, {"all"});
  ASSERT_TRUE(all) << all.message();
  ASSERT_EQ(all->clips.size(), 2u);
  EXPECT_EQ(all->clips[0].name, "wave");
  EXPECT_EQ(all->clips[1].name, "bend");
  EXPECT_EQ(all->frame_count(), all->clips[0].frame_count + all->clips[1].frame_count);
  auto picked = load_clips({dir / "two.glb"}, o, {"1", "wave"});
  ASSERT_TRUE(picked) << picked.message();
  ASSERT_EQ(picked->clips.size(), 2u);
  EXPECT_EQ(picked->clips[0].name, "bend");
  EXPECT_EQ(picked->clips[1].name, "wave");
  auto twice = load_clips({dir / "two.glb", dir / "two.glb"}, o);
  ASSERT_TRUE(twice) << twice.message();
  ASSERT_EQ(twice->clips.size(), 2u);
  EXPECT_EQ(twice->clips[1].first_frame, twice->clips[0].frame_count);
  o.weld = true;
  auto welded = load_clips({dir / "two.glb"}, o, {"all"});
  ASSERT_TRUE(welded) << welded.message();
  EXPECT_EQ(welded->clips.size(), 2u) << "welding keeps the clip table";
  auto missing = load_clips({dir / "two.glb"}, o, {"run"});
  EXPECT_FALSE(missing);
  // Two animations of one name are still two clips, each with its own frames.
  Rig same = test::two_clip_rig(12, 4, 6);
  same.clips[1].name = "wave";
  ASSERT_TRUE(write_gltf(dir / "same.glb", same));
  o.weld = false;
  auto both = load_clips({dir / "same.glb"}, o, {"all"});
  ASSERT_TRUE(both) << both.message();
  ASSERT_EQ(both->clips.size(), 2u);
  const size_t n = both->clips[0].frame_count * both->rest.size();
  EXPECT_FALSE(std::equal(both->frames.begin() + std::ptrdiff_t(n / both->clips[0].frame_count),
                          both->frames.begin() + std::ptrdiff_t(n),
                          both->frames.begin() + std::ptrdiff_t(both->clips[1].first_frame * both->rest.size() +
                                                                n / both->clips[0].frame_count)))
      << "the second clip must be the second animation, not the first again";
}

TEST(RigFileClips, TheClipTableRoundTripsAndOlderFilesAreOneClip) {
  const Rig rig = test::two_clip_rig(12, 4, 6);
  for (bool lossless : {false, true}) {
    RigQuantization q;
    q.lossless = lossless;
    auto bytes = encode_rig_file(rig, q);
    ASSERT_TRUE(bytes) << bytes.message();
    auto back = load_rig(*bytes);
    ASSERT_TRUE(back) << back.message();
    ASSERT_EQ(back->clips.size(), 2u);
    for (size_t c = 0; c < 2; ++c) {
      EXPECT_EQ(back->clips[c].name, rig.clips[c].name);
      EXPECT_EQ(back->clips[c].fps, rig.clips[c].fps);
      EXPECT_EQ(back->clips[c].first_frame, rig.clips[c].first_frame);
      EXPECT_EQ(back->clips[c].frame_count, rig.clips[c].frame_count);
    }
    if (lossless) {
      EXPECT_EQ(back->rotations, rig.rotations);
    }
    auto info = inspect_rig_file(*bytes);
    ASSERT_TRUE(info);
    EXPECT_EQ(info->clips.size(), 2u);
  }
  auto old = load_rig(test::kGoldenRigV6);
  ASSERT_TRUE(old) << old.message();
  ASSERT_EQ(old->clip_list().size(), 1u);
  EXPECT_EQ(old->clip_list()[0].name, "chain");
  EXPECT_EQ(old->clip_list()[0].frame_count, old->frame_count());
}

// add_clips_to_rig_file: the mesh, skin, skeleton and the old clips' tracks stay byte for byte,
// and the new clip decodes to its tracks within the file's quantization.
TEST(RigFileClips, AddingAClipKeepsEveryOtherByte) {
  const Rig rig = test::two_clip_rig(12, 4, 6);
  const Rig first = only_clip(rig, 0), second = only_clip(rig, 1);
  for (bool lossless : {false, true}) {
    RigQuantization q;
    q.lossless = lossless;
    auto bytes = encode_rig_file(first, q);
    ASSERT_TRUE(bytes) << bytes.message();
    const Clip added{"bend", 30.0f, 0, 6};
    auto grown = add_clips_to_rig_file(*bytes, std::vector<Clip>{added}, second.rotations, second.translations);
    ASSERT_TRUE(grown) << grown.message();
    const auto before = test::sections_of(*bytes), after = test::sections_of(*grown);
    ASSERT_EQ(after.size(), 7u);
    for (size_t s : {1, 2, 3, 4, 6}) EXPECT_EQ(after[s], before[s]) << "section " << s;
    ASSERT_GE(after[5].size(), before[5].size());
    EXPECT_TRUE(std::equal(before[5].begin(), before[5].end(), after[5].begin())) << "the old clip's tracks";
    auto back = load_rig(*grown), old = load_rig(*bytes);
    ASSERT_TRUE(back && old);
    ASSERT_EQ(back->clip_list().size(), 2u);
    EXPECT_EQ(back->clip_list()[1].name, "bend");
    const size_t J = rig.bone_count();
    EXPECT_TRUE(std::equal(old->rotations.begin(), old->rotations.end(), back->rotations.begin()));
    EXPECT_EQ(back->skin_weights, old->skin_weights);
    for (size_t n = 0; n < second.rotations.size(); ++n) {
      const float got = back->rotations[4 * 6 * J + n];
      EXPECT_NEAR(std::fabs(got), std::fabs(second.rotations[n]), lossless ? 0.0f : 2e-3f) << n;
    }
    for (size_t n = 0; n < second.translations.size(); ++n)
      EXPECT_NEAR(back->translations[3 * 6 * J + n], second.translations[n], lossless ? 0.0f : 2e-3f) << n;
    auto errors = clip_errors(*back, played(second, "bend"), 1);
    ASSERT_TRUE(errors) << errors.message();
    EXPECT_LT((*errors)[0].erms, 1.0);
  }
  // Wrong sizes are refused with a reason.
  auto bytes = encode_rig_file(first);
  ASSERT_TRUE(bytes);
  auto bad = add_clips_to_rig_file(*bytes, std::vector<Clip>{Clip{"x", 30.0f, 0, 7}}, second.rotations, second.translations);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.message().find("7 frames"), std::string::npos) << bad.message();
  // A file of an older version is rewritten in the current one, then grows.
  const Rig chain = test::chain_rig(4, 2, 2);
  auto from_old = add_clips_to_rig_file(test::kGoldenRigV6, std::vector<Clip>{Clip{"again", 24.0f, 0, 2}}, chain.rotations,
                                        chain.translations);
  ASSERT_TRUE(from_old) << from_old.message();
  auto old_grown = load_rig(*from_old);
  ASSERT_TRUE(old_grown) << old_grown.message();
  EXPECT_EQ(old_grown->clip_list().size(), 2u);
  EXPECT_EQ(inspect_rig_file(*from_old)->version, kRigFileVersion);
  // A version-8 file, which states no per-bone precision, grows in place into the current version
  // with the table its new clip was stored at; its old clip's tracks stay as they were.
  auto from_v8 = add_clips_to_rig_file(test::kGoldenRigV8, std::vector<Clip>{Clip{"again", 24.0f, 0, 2}}, chain.rotations,
                                       chain.translations);
  ASSERT_TRUE(from_v8) << from_v8.message();
  auto v8_info = inspect_rig_file(*from_v8);
  ASSERT_TRUE(v8_info) << v8_info.message();
  EXPECT_EQ(v8_info->version, kRigFileVersion);
  ASSERT_EQ(v8_info->bone_rotation_bits.size(), chain.bone_count());
  for (int b : v8_info->bone_rotation_bits) EXPECT_LE(b, v8_info->rotation_bits);
  const auto v8_before = test::sections_of(test::kGoldenRigV8), v8_after = test::sections_of(*from_v8);
  ASSERT_EQ(v8_after.size(), 7u);
  EXPECT_TRUE(std::equal(v8_before[5].begin(), v8_before[5].end(), v8_after[5].begin())) << "the old clip's tracks";
  EXPECT_TRUE(load_rig(*from_v8));
}

// The export of a character holds one named glTF animation per clip, each playing what the
// runtime plays for that clip.
TEST(GltfExportClips, EachClipIsANamedAnimationThatPlaysLikeTheRig) {
  test::ScratchDir dir;
  const Rig rig = test::two_clip_rig(20, 5, 7);
  ASSERT_TRUE(write_gltf(dir / "two.glb", rig));
  auto names = list_gltf_clips(dir / "two.glb");
  ASSERT_TRUE(names) << names.message();
  EXPECT_EQ(*names, (std::vector<std::string>{"wave", "bend"}));
  Rig expected = rig;
  std::vector<uint16_t> u(rig.skin_weights.size());
  weights_to_unorm16(rig.skin_weights, u);
  for (size_t n = 0; n < u.size(); ++n) expected.skin_weights[n] = float(u[n]) / 65535.0f;
  const double diag = bounding_box_diagonal(rig.rest_positions);
  for (size_t c = 0; c < 2; ++c) {
    const Clip& clip = rig.clips[c];
    GltfBakeOptions o;
    o.fps = clip.fps;
    o.clip = clip.name;
    auto baked = bake_gltf(dir / "two.glb", o);
    ASSERT_TRUE(baked) << baked.message();
    ASSERT_EQ(baked->frame_count(), clip.frame_count) << clip.name;
    std::vector<float> frame(rig.rest_positions.size());
    double worst = 0;
    for (size_t k = 0; k < clip.frame_count; ++k) {
      reconstruct_frame(expected, clip.first_frame + k, frame);
      const auto b = baked->frame(k);
      for (size_t n = 0; n < frame.size(); ++n) worst = std::max(worst, double(std::fabs(b[n] - frame[n])));
    }
    EXPECT_LE(worst, 1e-5 * diag) << clip.name;
  }
}

}  // namespace
}  // namespace ossify
