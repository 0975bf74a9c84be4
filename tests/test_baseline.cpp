// The vertex-animation baseline of DESIGN.md §5, which every size report is compared with.
#include <gtest/gtest.h>

#include <cmath>

#include "ossify/formats/vertex_animation_baseline.h"
#include "test_support.h"

namespace ossify {
namespace {

MeshAnimation wavy_grid(int n, int frames, bool still) {
  MeshAnimation a;
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x) a.rest.insert(a.rest.end(), {float(x) / float(n - 1), float(y) / float(n - 1), 0.0f});
  for (int y = 0; y + 1 < n; ++y)
    for (int x = 0; x + 1 < n; ++x) {
      const uint32_t v = uint32_t(y * n + x);
      a.triangles.insert(a.triangles.end(), {v, v + 1, v + uint32_t(n), v + 1, v + uint32_t(n) + 1, v + uint32_t(n)});
    }
  for (int k = 0; k < frames; ++k)
    for (size_t i = 0; i < a.rest.size(); i += 3) {
      const float z = still ? 0.0f : 0.1f * std::sin(6.0f * a.rest[i] + 0.3f * float(k));
      a.frames.insert(a.frames.end(), {a.rest[i], a.rest[i + 1], z});
    }
  return a;
}

TEST(Baseline, SixteenBitsIsNearlyExactAndDeltasWinOnSlowMotion) {
  const MeshAnimation a = wavy_grid(20, 10, false);
  auto r = vertex_animation_baseline(a, 16);
  ASSERT_TRUE(r) << r.message();
  EXPECT_LT(r->erms, 0.01);  // half a step of 1/65535 of the extent, per coordinate
  EXPECT_GT(r->triangle_bytes, 0u);
  EXPECT_EQ(r->bytes, std::min(r->frame_by_frame_bytes, r->delta_bytes));
  EXPECT_GT(r->ratio, 1.0);
  auto coarse = vertex_animation_baseline(a, 8);
  ASSERT_TRUE(coarse);
  EXPECT_LT(coarse->bytes, r->bytes);
  EXPECT_GT(coarse->erms, r->erms);
}

TEST(Baseline, AStillAnimationCostsLittleMoreThanOneFrameAsDeltas) {
  const MeshAnimation one = wavy_grid(20, 1, true), many = wavy_grid(20, 30, true);
  auto a = vertex_animation_baseline(one), b = vertex_animation_baseline(many);
  ASSERT_TRUE(a && b);
  EXPECT_LT(b->delta_bytes, a->delta_bytes + 30 * 200) << "29 all-zero delta frames should cost almost nothing";
  EXPECT_LT(b->delta_bytes, b->frame_by_frame_bytes);
  EXPECT_FALSE(vertex_animation_baseline(MeshAnimation{}));
}

}  // namespace
}  // namespace ossify
