#include <set>
#include <tuple>

#include "ossify/formats/gltf_bake.h"
#include "ossify/formats/weld.h"
#include "test_support.h"

using namespace ossify;

TEST(Weld, MergesOnlyVerticesEqualInEveryFrame) {
  MeshAnimation a;
  // Vertices 0 and 3 coincide everywhere; 1 and 4 coincide at rest but part in frame 1.
  a.rest = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 1, 1, 0};
  a.triangles = {0, 1, 2, 3, 4, 5};
  a.frames = a.rest;
  a.frames.insert(a.frames.end(), a.rest.begin(), a.rest.end());
  a.frames[18 + 12] = 2.0f;  // frame 1, vertex 4, x
  a.frames[18 + 9] = -0.0f;  // frame 1, vertex 3, x: -0 equals +0
  WeldResult w = weld_coincident_vertices(a);
  EXPECT_EQ(w.animation.vertex_count(), 5u);
  EXPECT_EQ(w.original_to_welded, (std::vector<uint32_t>{0, 1, 2, 0, 3, 4}));
  EXPECT_EQ(w.welded_to_original, (std::vector<uint32_t>{0, 1, 2, 4, 5}));
  EXPECT_EQ(w.animation.triangles, (std::vector<uint32_t>{0, 1, 2, 0, 3, 4}));
  // Unwelding per-vertex data restores the input order.
  auto back = unweld(w.animation.rest, w.original_to_welded, 3);
  EXPECT_EQ(back, a.rest);
}

TEST(WeldData, FoxWeldsToDistinctPositions) {
  OSSIFY_REQUIRE_DATA(path, "gltf-Fox/Fox.glb", false);
  for (const char* clip : {"Survey", "Walk", "Run"}) {
    auto a = bake_gltf(path, {30, clip});
    ASSERT_TRUE(a) << a.message();
    ASSERT_EQ(a->vertex_count(), 1728u);
    // Count distinct full trajectories independently.
    std::set<std::vector<float>> distinct;
    for (size_t i = 0; i < a->vertex_count(); ++i) {
      std::vector<float> key(a->rest.begin() + long(3 * i), a->rest.begin() + long(3 * i + 3));
      for (size_t k = 0; k < a->frame_count(); ++k) key.insert(key.end(), &a->frame(k)[3 * i], &a->frame(k)[3 * i] + 3);
      distinct.insert(key);
    }
    WeldResult w = weld_coincident_vertices(*a);
    EXPECT_EQ(w.animation.vertex_count(), distinct.size()) << clip;
    EXPECT_LT(w.animation.vertex_count(), 1728u / 3);
    for (size_t k = 0; k < a->frame_count(); ++k)
      for (size_t i = 0; i < a->vertex_count(); ++i)
        for (int c = 0; c < 3; ++c)
          ASSERT_EQ(w.animation.frame(k)[3 * w.original_to_welded[i] + size_t(c)], a->frame(k)[3 * i + size_t(c)]);
  }
}
