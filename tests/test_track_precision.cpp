// Per-bone track precision (track_precision.h): which bones the writer stores coarser, and what
// that saves in a file and costs in its error.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "ossify/encoder/encode.h"
#include "ossify/formats/load_animation.h"
#include "ossify/formats/rig_file.h"
#include "ossify/formats/rig_reconstruction.h"
#include "ossify/formats/track_precision.h"

namespace ossify {
namespace {

// Four bones with their joints at the origin: bones 0 and 1 each carry four vertices 2 away,
// bone 2 one vertex 0.5 away, bone 3 nothing. A_j = 16, 16, 0.25, 0 and W_j = 4, 4, 1, 0, so the
// carried means are A = 32.25 / 3 and W = 3.
Rig four_bones() {
  Rig rig;
  rig.parents = {-1, 0, 1, 2};
  rig.joints.assign(12, 0.0f);
  auto add = [&](float x, uint16_t bone) {
    rig.rest_positions.insert(rig.rest_positions.end(), {x, 0.0f, 0.0f});
    rig.skin_bones.insert(rig.skin_bones.end(), {bone, 0, 0, 0});
    rig.skin_weights.insert(rig.skin_weights.end(), {1.0f, 0.0f, 0.0f, 0.0f});
  };
  for (int n = 0; n < 4; ++n) add(2.0f, 0), add(-2.0f, 1);
  add(0.5f, 2);
  return rig;
}

TEST(TrackPrecision, SmallBonesTakeFewerBitsAndLargerStepsAndNoBoneIsFinerThanTheFile) {
  const Rig rig = four_bones();
  const TrackPrecision p = track_precision(rig, 12, 0.01, 0.0);
  // Bones at or above the mean lever keep the file's bits; bone 2's √A is 6.6 times below the
  // mean's (round(log2 6.6) = 3 bits fewer); bone 3 carries nothing and takes the floor, 6 fewer.
  EXPECT_EQ(p.rotation_bits, (std::vector<int>{12, 12, 9, 6}));
  // Bone 2's √W is √3 below the mean's: one doubling of its step; bone 3 the coarsest, 2^6.
  EXPECT_EQ(p.translation_shift, (std::vector<int>{0, 0, 1, 6}));
  EXPECT_DOUBLE_EQ(p.translation_unit, 0.01);
  // The filter's floor of 4 bits holds however coarse the file.
  EXPECT_EQ(track_precision(rig, 8, 0.01, 0.0).rotation_bits, (std::vector<int>{8, 8, 5, 4}));
  // Off, every bone takes the file's settings; the unit never goes below the int32 floor.
  const TrackPrecision uniform = track_precision(rig, 12, 0.01, 0.0, false);
  EXPECT_EQ(uniform.rotation_bits, (std::vector<int>{12, 12, 12, 12}));
  EXPECT_EQ(uniform.translation_shift, (std::vector<int>{0, 0, 0, 0}));
  const TrackPrecision floored = track_precision(rig, 12, 0.01, 0.04);
  EXPECT_DOUBLE_EQ(floored.translation_unit, 0.04);
  EXPECT_EQ(floored.translation_shift, (std::vector<int>{0, 0, 0, 4}));  // 0.64 = 16 units of 0.04
  // A skin that carries no bone at all leaves the file's settings as they are.
  Rig bare = rig;
  std::fill(bare.skin_weights.begin(), bare.skin_weights.end(), 0.0f);
  EXPECT_EQ(track_precision(bare, 12, 0.01, 0.0).rotation_bits, (std::vector<int>{12, 12, 12, 12}));
}

// The Fox's Run (welded, 24 bones, the defaults), stored at the level its `encode -o` file
// takes: per bone, its toes, ears and tail tip are stored coarser, for fewer bytes at about the
// same error.
TEST(TrackPrecision, TheFoxsRunStoresInFewerBytesAtTheSameError) {
  LoadOptions lo;
  lo.clip = "Run";
  lo.weld = true;
  auto a = load_mesh_animation(std::string(OSSIFY_SOURCE_DIR) + "/samples/data/Fox.glb", lo);
  ASSERT_TRUE(a) << a.message();
  encoder::EncodeOptions o;
  o.bones = 24;
  auto r = encoder::encode(*a, o);
  ASSERT_TRUE(r) << r.message();
  RigQuantization per_bone = quantization_level(7), uniform = per_bone;
  uniform.per_bone_tracks = false;
  const TrackPrecision p = track_precision(r->rig, per_bone.rotation_bits, 1.0, 0.0);
  const int coarser = int(std::count_if(p.rotation_bits.begin(), p.rotation_bits.end(), [&](int b) { return b < per_bone.rotation_bits; }));
  auto x = encode_rig_file(r->rig, per_bone), y = encode_rig_file(r->rig, uniform);
  ASSERT_TRUE(x && y);
  auto back_x = load_rig(*x), back_y = load_rig(*y);
  ASSERT_TRUE(back_x && back_y);
  const double ex = rig_error(*back_x, *a)->erms, ey = rig_error(*back_y, *a)->erms;
  std::printf("Fox Run, level 7: %d of 24 bones coarser; per bone %zu B, erms %.5f; uniform %zu B, erms %.5f\n", coarser,
              x->size(), ex, y->size(), ey);
  EXPECT_GT(coarser, 0);
  EXPECT_LT(x->size(), y->size());
  EXPECT_LE(ex, 1.01 * ey);
  // `encode -o`'s search: within the 2% budget either way; searched once per layout (--effort
  // best), never a larger file than the one search.
  auto one = encode_rig_file_smallest_within_budget(r->rig, *a, 0.02), both = encode_rig_file_smallest_within_budget(r->rig, *a, 0.02, true);
  ASSERT_TRUE(one && both);
  EXPECT_LE(one->stored.erms, 1.02 * one->float_erms);
  EXPECT_LE(both->stored.erms, 1.02 * both->float_erms);
  EXPECT_LE(both->bytes.size(), one->bytes.size());
  EXPECT_LE(one->bytes.size(), y->size());
}

}  // namespace
}  // namespace ossify
