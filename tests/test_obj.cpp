#include <cmath>

#include "ossify/formats/obj_mesh.h"
#include "ossify/formats/obj_sequence.h"
#include "test_support.h"

using namespace ossify;
using ossify::test::ScratchDir;
using ossify::test::write_text;

namespace {

const char* kQuad =
    "# a quad and a triangle\n"
    "o thing\n"
    "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 0.5 1e-1\n"
    "vn 0 0 1\nvt 0 0\n"
    "s off\nusemtl m\n"
    "f 1/1/1 2/1/1 3/1/1 4/1/1\n"
    "f -1//1 1//1 2//1\n";

// A mesh in the same topology with each coordinate moved by `dx`.
std::string quad_frame(float dx) {
  std::string s;
  const float p[5][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0.5f, 0.5f, 0.1f}};
  char buf[96];
  for (auto& v : p) {
    std::snprintf(buf, sizeof buf, "v %.9g %.9g %.9g\n", v[0] + dx, v[1], v[2]);
    s += buf;
  }
  return s + "f 1 2 3 4\nf 5 1 2\n";
}

}  // namespace

TEST(Obj, ParsesAllFaceFormsAndTriangulatesPolygons) {
  auto mesh = parse_obj(kQuad, "quad.obj");
  ASSERT_TRUE(mesh) << mesh.message();
  EXPECT_EQ(mesh->positions.size(), 15u);
  EXPECT_FLOAT_EQ(mesh->positions[14], 0.1f);
  // The quad is fanned from its first corner; the negative index -1 is vertex 5.
  std::vector<uint32_t> expected = {0, 1, 2, 0, 2, 3, 4, 0, 1};
  EXPECT_EQ(mesh->triangles, expected);
  EXPECT_EQ(mesh->triangle_lines, (std::vector<uint32_t>{12, 12, 13}));
}

TEST(Obj, PlainAndSlashForms) {
  auto mesh = parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1\nf 1 2 3\nf 3//1 2//1 1//1\r\n", "x.obj");
  ASSERT_TRUE(mesh) << mesh.message();
  EXPECT_EQ(mesh->triangles, (std::vector<uint32_t>{0, 1, 2, 0, 1, 2, 2, 1, 0}));
}

TEST(Obj, RejectsNanAndInfNamingFileAndLine) {
  auto a = parse_obj("v 0 0 0\nv nan 0 0\n", "bad.obj");
  ASSERT_FALSE(a);
  EXPECT_NE(a.message().find("bad.obj:2"), std::string::npos) << a.message();
  EXPECT_NE(a.message().find("NaN or Inf"), std::string::npos) << a.message();
  auto b = parse_obj("v 0 0 inf\n", "inf.obj");
  ASSERT_FALSE(b);
  EXPECT_NE(b.message().find("inf.obj:1"), std::string::npos) << b.message();
}

TEST(Obj, RejectsOutOfRangeAndZeroIndices) {
  for (const char* face : {"f 1 2 4\n", "f 0 1 2\n", "f -4 1 2\n"}) {
    auto r = parse_obj(std::string("v 0 0 0\nv 1 0 0\nv 0 1 0\n") + face, "idx.obj");
    ASSERT_FALSE(r) << face;
    EXPECT_NE(r.message().find("idx.obj:4"), std::string::npos) << r.message();
    EXPECT_NE(r.message().find("out of range"), std::string::npos) << r.message();
  }
}

TEST(Obj, RejectsMalformedTokensAndShortFaces) {
  auto a = parse_obj("v 0 0 x\n", "m.obj");
  ASSERT_FALSE(a);
  EXPECT_NE(a.message().find("malformed coordinate"), std::string::npos);
  auto b = parse_obj("v 0 0 0\nv 1 0 0\nf 1 2\n", "m.obj");
  ASSERT_FALSE(b);
  EXPECT_NE(b.message().find("at least 3"), std::string::npos);
  auto c = parse_obj("v 0 0\n", "m.obj");
  ASSERT_FALSE(c);
  EXPECT_NE(c.message().find("fewer than 3"), std::string::npos);
  auto d = parse_obj("v 0 0 0\nf a b c\n", "m.obj");
  ASSERT_FALSE(d);
  EXPECT_NE(d.message().find("malformed face"), std::string::npos);
}

TEST(Obj, FormatReadsBackExactly) {
  std::vector<float> p = {0.1f, -2.5e-7f, 3.14159274f, 1e10f, -0.0f, 123456.789f, 1, 2, 3};
  std::vector<uint32_t> t = {0, 1, 2};
  auto mesh = parse_obj(format_obj(p, t), "rt.obj");
  ASSERT_TRUE(mesh) << mesh.message();
  EXPECT_EQ(mesh->positions, p);
  EXPECT_EQ(mesh->triangles, t);
}

TEST(ObjSequence, OrdersFramesNumericallyAndFindsReference) {
  ScratchDir dir;
  for (int k : {10, 2, 1}) write_text(dir / (std::to_string(k) + ".obj"), quad_frame(float(k)));
  write_text(dir / "thing-reference.obj", quad_frame(-1));
  auto anim = read_obj_sequence(dir.path.string());
  ASSERT_TRUE(anim) << anim.message();
  ASSERT_EQ(anim->frame_count(), 3u);
  EXPECT_TRUE(anim->rest_is_separate);
  EXPECT_FLOAT_EQ(anim->rest[0], -1);
  EXPECT_FLOAT_EQ(anim->frame(0)[0], 1);
  EXPECT_FLOAT_EQ(anim->frame(1)[0], 2);
  EXPECT_FLOAT_EQ(anim->frame(2)[0], 10);
  EXPECT_EQ(anim->triangle_count(), 3u);
}

TEST(ObjSequence, WithoutReferenceRestIsFrameZero) {
  ScratchDir dir;
  write_text(dir / "a-01.obj", quad_frame(0.5f));
  write_text(dir / "a-02.obj", quad_frame(0.7f));
  auto anim = read_obj_sequence(dir.path.string());
  ASSERT_TRUE(anim) << anim.message();
  EXPECT_FALSE(anim->rest_is_separate);
  EXPECT_EQ(anim->frame_count(), 2u);
  EXPECT_FLOAT_EQ(anim->rest[0], 0.5f);
}

TEST(ObjSequence, RejectsEmptyFolder) {
  ScratchDir dir;
  write_text(dir / "notes.txt", "nothing");
  auto r = read_obj_sequence(dir.path.string());
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find(dir.path.string()), std::string::npos);
  EXPECT_NE(r.message().find("no .obj frames"), std::string::npos);
}

TEST(ObjSequence, RejectsDifferentVertexCountNamingTheFile) {
  ScratchDir dir;
  write_text(dir / "f1.obj", quad_frame(0));
  write_text(dir / "f2.obj", quad_frame(0) + "v 9 9 9\n");
  auto r = read_obj_sequence(dir.path.string());
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("f2.obj"), std::string::npos) << r.message();
  EXPECT_NE(r.message().find("6 vertices"), std::string::npos) << r.message();
}

TEST(ObjSequence, RejectsDifferentFacesNamingTheFirstDifference) {
  ScratchDir dir;
  write_text(dir / "f1.obj", quad_frame(0));
  std::string other = quad_frame(0);
  other.replace(other.find("f 5 1 2"), 7, "f 5 2 1");
  write_text(dir / "f2.obj", other);
  auto r = read_obj_sequence(dir.path.string());
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("f2.obj:7: face 3"), std::string::npos) << r.message();
}

TEST(ObjSequence, ParseErrorNamesTheFrameFile) {
  ScratchDir dir;
  write_text(dir / "f1.obj", quad_frame(0));
  write_text(dir / "f2.obj", "v 0 0 nan\n");
  auto r = read_obj_sequence(dir.path.string());
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("f2.obj:1"), std::string::npos) << r.message();
}

TEST(ObjSequence, WriteThenReadIsExact) {
  ScratchDir dir;
  for (int k = 1; k <= 3; ++k) write_text(dir / ("in-" + std::to_string(k) + ".obj"), quad_frame(0.1f * float(k)));
  write_text(dir / "in-reference.obj", quad_frame(-0.3f));
  auto a = read_obj_sequence(dir.path.string());
  ASSERT_TRUE(a) << a.message();
  std::string out = dir / "out";
  ASSERT_TRUE(write_obj_sequence(*a, out, "x"));
  auto b = read_obj_sequence(out);
  ASSERT_TRUE(b) << b.message();
  EXPECT_EQ(a->rest, b->rest);
  EXPECT_EQ(a->frames, b->frames);
  EXPECT_EQ(a->triangles, b->triangles);
  EXPECT_TRUE(b->rest_is_separate);
}

// ---- real data ----

TEST(ObjSequenceData, HorseGallop) {
  OSSIFY_REQUIRE_DATA(dir, "horse-gallop", true);
  auto anim = read_obj_sequence(dir);
  ASSERT_TRUE(anim) << anim.message();
  EXPECT_EQ(anim->frame_count(), 48u);
  EXPECT_EQ(anim->vertex_count(), 8431u);
  EXPECT_EQ(anim->triangle_count(), 16843u);
  // The rest mesh is the reference file, not frame 1.
  EXPECT_TRUE(anim->rest_is_separate);
  auto ref = read_obj(dir + "/horse-gallop-reference.obj");
  ASSERT_TRUE(ref);
  EXPECT_EQ(anim->rest, ref->positions);
  auto f1 = read_obj(dir + "/horse-gallop-01.obj");
  ASSERT_TRUE(f1);
  EXPECT_TRUE(std::equal(f1->positions.begin(), f1->positions.end(), anim->frame(0).begin()));
  auto f48 = read_obj(dir + "/horse-gallop-48.obj");
  ASSERT_TRUE(f48);
  EXPECT_TRUE(std::equal(f48->positions.begin(), f48->positions.end(), anim->frame(47).begin()));
}

TEST(ObjSequenceData, HorseCollapseIsInNumericOrder) {
  OSSIFY_REQUIRE_DATA(dir, "horse-collapse", true);
  auto anim = read_obj_sequence(dir);
  ASSERT_TRUE(anim) << anim.message();
  ASSERT_EQ(anim->frame_count(), 53u);
  EXPECT_EQ(anim->vertex_count(), 8431u);
  EXPECT_FALSE(anim->rest_is_separate);
  for (int k : {1, 2, 9, 10, 11, 53}) {
    auto f = read_obj(dir + "/" + std::to_string(k) + ".obj");
    ASSERT_TRUE(f);
    EXPECT_TRUE(std::equal(f->positions.begin(), f->positions.end(), anim->frame(size_t(k - 1)).begin())) << k;
  }
}

TEST(ObjSequenceData, CatAndLionPoses) {
  OSSIFY_REQUIRE_DATA(cat, "cat-poses", true);
  OSSIFY_REQUIRE_DATA(lion, "lion-poses", true);
  auto c = read_obj_sequence(cat);
  ASSERT_TRUE(c) << c.message();
  EXPECT_EQ(c->frame_count(), 9u);
  EXPECT_EQ(c->vertex_count(), 7207u);
  EXPECT_EQ(c->triangle_count(), 14410u);
  EXPECT_TRUE(c->rest_is_separate);
  auto l = read_obj_sequence(lion);
  ASSERT_TRUE(l) << l.message();
  EXPECT_EQ(l->frame_count(), 9u);
  EXPECT_EQ(l->vertex_count(), 5000u);
  EXPECT_EQ(l->triangle_count(), 9996u);
}
