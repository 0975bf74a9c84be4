#include <cmath>
#include <cstring>

#include "../formats/src/byte_io.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/obj_mesh.h"
#include "ossify/formats/obj_sequence.h"
#include "ossify/formats/point_cache.h"
#include "test_support.h"

using namespace ossify;
using ossify::test::ScratchDir;
using ossify::test::write_text;

namespace {

// A small animation of a wavy strip: 12 vertices, 10 triangles, 5 frames with awkward floats.
MeshAnimation strip() {
  MeshAnimation a;
  const int n = 6;
  for (int i = 0; i < n; ++i)
    for (int r = 0; r < 2; ++r) a.rest.insert(a.rest.end(), {float(i) * 0.1f, float(r) / 3.0f, 0.0f});
  for (int i = 0; i + 1 < n; ++i) {
    uint32_t b = uint32_t(2 * i);
    a.triangles.insert(a.triangles.end(), {b, b + 2, b + 1, b + 1, b + 2, b + 3});
  }
  for (int k = 0; k < 5; ++k)
    for (size_t v = 0; v < a.rest.size(); v += 3)
      a.frames.insert(a.frames.end(), {a.rest[v], a.rest[v + 1], std::sin(a.rest[v] * 7.0f + float(k) / 7.0f) * 1e-3f});
  a.rest_is_separate = true;
  return a;
}

}  // namespace

TEST(PointCache, ObjToPc2ToObjIsExact) {
  ScratchDir dir;
  MeshAnimation a = strip();
  ASSERT_TRUE(write_obj_sequence(a, dir / "objs", "s"));
  auto from_obj = read_obj_sequence(dir / "objs");
  ASSERT_TRUE(from_obj) << from_obj.message();
  ASSERT_TRUE(write_pc2(*from_obj, dir / "s.pc2"));
  auto pc2 = read_pc2(dir / "s.pc2", dir / "objs/s-reference.obj");
  ASSERT_TRUE(pc2) << pc2.message();
  EXPECT_EQ(pc2->frames, a.frames);
  EXPECT_EQ(pc2->rest, a.rest);
  EXPECT_EQ(pc2->triangles, a.triangles);
  ASSERT_TRUE(write_obj_sequence(*pc2, dir / "back", "b"));
  auto back = read_obj_sequence(dir / "back");
  ASSERT_TRUE(back) << back.message();
  EXPECT_EQ(back->frames, a.frames);
  // The header is exactly what the format says.
  auto bytes = read_file(dir / "s.pc2");
  ASSERT_TRUE(bytes);
  ASSERT_EQ(bytes->size(), 32u + 12u * 12u * 5u);
  EXPECT_EQ(std::memcmp(bytes->data(), "POINTCACHE2\0", 12), 0);
  const auto* p = reinterpret_cast<const unsigned char*>(bytes->data());
  EXPECT_EQ(detail::load_u32<false>(p + 12), 1u);
  EXPECT_EQ(detail::load_u32<false>(p + 16), 12u);
  EXPECT_EQ(detail::load_u32<false>(p + 28), 5u);
}

TEST(PointCache, ObjToMddIsExactAndBigEndian) {
  ScratchDir dir;
  MeshAnimation a = strip();
  a.fps = 24;
  write_text(dir / "rest.obj", format_obj(a.rest, a.triangles));
  ASSERT_TRUE(write_mdd(a, dir / "s.mdd"));
  auto mdd = read_mdd(dir / "s.mdd", dir / "rest.obj");
  ASSERT_TRUE(mdd) << mdd.message();
  EXPECT_EQ(mdd->frames, a.frames);
  EXPECT_NEAR(mdd->fps, 24.0f, 1e-3f);
  auto bytes = read_file(dir / "s.mdd");
  ASSERT_TRUE(bytes);
  const auto* p = reinterpret_cast<const unsigned char*>(bytes->data());
  EXPECT_EQ(detail::load_u32<true>(p), 5u);
  EXPECT_EQ(detail::load_u32<true>(p + 4), 12u);
}

TEST(PointCache, MddAcceptsBlenderRestBlock) {
  ScratchDir dir;
  MeshAnimation a = strip();
  write_text(dir / "rest.obj", format_obj(a.rest, a.triangles));
  std::string out;
  detail::append_u32<true>(out, 5);
  detail::append_u32<true>(out, 12);
  for (int k = 0; k < 5; ++k) detail::append_f32<true>(out, float(k) / 30.0f);
  for (size_t n = 0; n < a.rest.size(); ++n) detail::append_f32<true>(out, a.rest[n] + 5.0f);  // rest block
  for (float f : a.frames) detail::append_f32<true>(out, f);
  write_text(dir / "b.mdd", out);
  auto mdd = read_mdd(dir / "b.mdd", dir / "rest.obj");
  ASSERT_TRUE(mdd) << mdd.message();
  EXPECT_EQ(mdd->frame_count(), 5u);
  EXPECT_EQ(mdd->frames, a.frames);
  EXPECT_FLOAT_EQ(mdd->rest[0], a.rest[0] + 5.0f);
}

TEST(PointCache, Pc2RejectsWrongSizeSignatureAndVersion) {
  ScratchDir dir;
  MeshAnimation a = strip();
  write_text(dir / "rest.obj", format_obj(a.rest, a.triangles));
  ASSERT_TRUE(write_pc2(a, dir / "s.pc2"));
  auto bytes = read_file(dir / "s.pc2");
  ASSERT_TRUE(bytes);

  write_text(dir / "short.pc2", bytes->substr(0, bytes->size() - 4));
  auto r = read_pc2(dir / "short.pc2", dir / "rest.obj");
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("short.pc2"), std::string::npos);
  EXPECT_NE(r.message().find("needs " + std::to_string(bytes->size())), std::string::npos) << r.message();

  write_text(dir / "long.pc2", *bytes + "x");
  EXPECT_FALSE(read_pc2(dir / "long.pc2", dir / "rest.obj"));

  std::string sig = *bytes;
  sig[0] = 'X';
  write_text(dir / "sig.pc2", sig);
  r = read_pc2(dir / "sig.pc2", dir / "rest.obj");
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("POINTCACHE2"), std::string::npos);

  std::string ver = *bytes;
  ver[12] = 2;
  write_text(dir / "ver.pc2", ver);
  r = read_pc2(dir / "ver.pc2", dir / "rest.obj");
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("version 2"), std::string::npos);

  write_text(dir / "tiny.pc2", "POINT");
  r = read_pc2(dir / "tiny.pc2", dir / "rest.obj");
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("truncated"), std::string::npos);
}

TEST(PointCache, RestMeshMustMatchAndBeGiven) {
  ScratchDir dir;
  MeshAnimation a = strip();
  ASSERT_TRUE(write_pc2(a, dir / "s.pc2"));
  auto r = read_pc2(dir / "s.pc2", "");
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("--rest"), std::string::npos);
  write_text(dir / "small.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  r = read_pc2(dir / "s.pc2", dir / "small.obj");
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("small.obj: has 3 vertices"), std::string::npos) << r.message();
  EXPECT_NE(r.message().find("12 points"), std::string::npos) << r.message();
}

TEST(PointCache, RejectsNanInFrames) {
  ScratchDir dir;
  MeshAnimation a = strip();
  a.frames[7] = std::nanf("");
  write_text(dir / "rest.obj", format_obj(a.rest, a.triangles));
  ASSERT_TRUE(write_mdd(a, dir / "nan.mdd"));
  auto r = read_mdd(dir / "nan.mdd", dir / "rest.obj");
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("nan.mdd"), std::string::npos);
  EXPECT_NE(r.message().find("NaN"), std::string::npos);
}

TEST(PointCache, MddRejectsWrongSize) {
  ScratchDir dir;
  MeshAnimation a = strip();
  write_text(dir / "rest.obj", format_obj(a.rest, a.triangles));
  ASSERT_TRUE(write_mdd(a, dir / "s.mdd"));
  auto bytes = read_file(dir / "s.mdd");
  ASSERT_TRUE(bytes);
  write_text(dir / "cut.mdd", bytes->substr(0, bytes->size() - 1));
  auto r = read_mdd(dir / "cut.mdd", dir / "rest.obj");
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("cut.mdd: MDD size"), std::string::npos) << r.message();
}

TEST(PointCacheData, HorseGallopThroughPc2AndMdd) {
  OSSIFY_REQUIRE_DATA(dir, "horse-gallop", true);
  auto a = read_obj_sequence(dir);
  ASSERT_TRUE(a) << a.message();
  ScratchDir out;
  ASSERT_TRUE(write_pc2(*a, out / "h.pc2"));
  auto p = read_pc2(out / "h.pc2", dir + "/horse-gallop-reference.obj");
  ASSERT_TRUE(p) << p.message();
  EXPECT_EQ(p->frames, a->frames);
  EXPECT_EQ(p->rest, a->rest);
  ASSERT_TRUE(write_mdd(*a, out / "h.mdd"));
  auto m = read_mdd(out / "h.mdd", dir + "/horse-gallop-reference.obj");
  ASSERT_TRUE(m) << m.message();
  EXPECT_EQ(m->frames, a->frames);
}
