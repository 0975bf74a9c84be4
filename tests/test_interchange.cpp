// Interchange: the glTF export plays back what the runtime plays (read back through our own glTF
// bake), and the Maya and Blender scripts carry exactly the rig's joints, weights and keys.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <glm/glm.hpp>
#include <glm/gtc/quaternion.hpp>

#include "ossify/formats/dcc_scripts.h"
#include "ossify/formats/gltf_bake.h"
#include "ossify/formats/gltf_export.h"
#include "ossify/formats/rig_reconstruction.h"
#include "ossify/formats/skin_unorm16.h"
#include "ossify/formats/utf8_text.h"
#include "ossify/formats/atomic_file.h"
#include "rig_fixture.h"
#include "test_support.h"

namespace ossify {
namespace {

// The rig with its weights as the export stores them (unorm16), which is what a client skins.
Rig with_unorm16_weights(Rig rig) {
  std::vector<uint16_t> u(rig.skin_weights.size());
  weights_to_unorm16(rig.skin_weights, u);
  for (size_t n = 0; n < u.size(); ++n) rig.skin_weights[n] = float(u[n]) / 65535.0f;
  return rig;
}

void expect_gltf_plays_the_rig(const Rig& rig, const std::string& path) {
  ASSERT_TRUE(write_gltf(path, rig));
  GltfBakeOptions o;
  o.fps = rig.fps;
  auto baked = bake_gltf(path, o);
  ASSERT_TRUE(baked) << baked.message();
  ASSERT_EQ(baked->vertex_count(), rig.vertex_count());
  ASSERT_EQ(baked->frame_count(), rig.frame_count());
  EXPECT_EQ(baked->triangles, rig.triangles);
  EXPECT_EQ(baked->reference.parents, rig.parents) << "the authored skeleton read back is the rig's";
  const Rig expected = with_unorm16_weights(rig);
  const double diag = bounding_box_diagonal(rig.rest_positions);
  std::vector<float> frame(rig.rest_positions.size());
  double worst = 0;
  for (size_t k = 0; k < rig.frame_count(); ++k) {
    reconstruct_frame(expected, k, frame);
    const auto b = baked->frame(k);
    for (size_t n = 0; n < frame.size(); ++n) worst = std::max(worst, double(std::fabs(b[n] - frame[n])));
  }
  EXPECT_LE(worst, 1e-5 * diag) << path;
}

TEST(GltfExport, RoundTripReproducesTheRigFrameByFrame) {
  test::ScratchDir dir;
  expect_gltf_plays_the_rig(test::chain_rig(30, 6, 9), dir / "chain.glb");
  expect_gltf_plays_the_rig(test::chain_rig(30, 6, 9), dir / "chain.gltf");
  expect_gltf_plays_the_rig(test::chain_rig(60, 300, 3), dir / "many_joints.glb");  // ushort joints
}

TEST(GltfExport, RefusesBadNamesAndRigsLeavingNothingBehind) {
  test::ScratchDir dir;
  Status st = write_gltf(dir / "x.obj", test::chain_rig());
  ASSERT_FALSE(st);
  EXPECT_NE(st.message().find("x.obj"), std::string::npos);
  Rig bad = test::chain_rig();
  bad.parents[0] = 2;
  EXPECT_FALSE(write_gltf(dir / "y.glb", bad));
  EXPECT_EQ(dir.file_count(), 0u);
}

nlohmann::json script_data(const std::string& script) {
  const std::string begin = "DATA = json.loads(r'''", end = "''')\n# --- ossify data end ---";
  const size_t a = script.find(begin), b = script.find(end);
  EXPECT_NE(a, std::string::npos);
  EXPECT_NE(b, std::string::npos);
  if (a == std::string::npos || b == std::string::npos) return {};
  return nlohmann::json::parse(script.substr(a + begin.size(), b - a - begin.size()));
}

void expect_script_carries_the_rig(const std::string& script, const Rig& rig, const std::string& path) {
  const auto d = script_data(script);
  ASSERT_FALSE(d.is_null());
  const size_t J = rig.bone_count(), F = rig.frame_count();
  EXPECT_EQ(d["joints"]["names"].size(), J);
  EXPECT_EQ(d["joints"]["parents"].get<std::vector<int>>(), rig.parents);
  EXPECT_EQ(d["frames"].get<size_t>(), F);
  EXPECT_EQ(d["positions"].size(), rig.rest_positions.size());
  EXPECT_EQ(d["triangles"].get<std::vector<uint32_t>>(), rig.triangles);
  ASSERT_EQ(d["skin"].size(), rig.vertex_count());
  for (size_t i = 0; i < rig.vertex_count(); ++i) {
    double sum = 0;
    EXPECT_LE(d["skin"][i].size(), 4u);
    for (auto& inf : d["skin"][i]) {
      const int j = inf[0].get<int>();
      const double w = inf[1].get<double>();
      sum += w;
      bool found = false;
      for (int s = 0; s < 4; ++s) found |= rig.skin_bones[4 * i + size_t(s)] == j && std::fabs(rig.skin_weights[4 * i + size_t(s)] - w) < 1e-7;
      EXPECT_TRUE(found) << "vertex " << i << " joint " << j;
    }
    EXPECT_NEAR(sum, 1.0, 1e-6);
  }
  ASSERT_EQ(d["tracks"]["rotation"].size(), 4 * F * J) << "one key per joint per frame";
  ASSERT_EQ(d["tracks"]["translation"].size(), 3 * F * J);
  // Values, not only counts: the rest positions and joints as the rig has them, and the local
  // tracks composed back down the hierarchy (here, in double precision: a child's rotation is its
  // parent's times its key, its joint point its parent's plus the parent's rotation of its key's
  // translation) give every bone's global rotation matrix and joint point in every frame.
  const std::vector<double> positions = d["positions"].get<std::vector<double>>(), rest = d["joints"]["rest"].get<std::vector<double>>();
  for (size_t n = 0; n < positions.size(); ++n) EXPECT_NEAR(positions[n], rig.rest_positions[n], 1e-6) << "position " << n;
  ASSERT_EQ(rest.size(), 3 * J);
  for (size_t n = 0; n < rest.size(); ++n) EXPECT_NEAR(rest[n], rig.joints[n], 1e-6) << "joint " << n;
  const std::vector<double> rot = d["tracks"]["rotation"].get<std::vector<double>>(),
                            trans = d["tracks"]["translation"].get<std::vector<double>>();
  double worst = 0;
  for (size_t k = 0; k < F; ++k) {
    std::vector<glm::dquat> g(J);
    std::vector<glm::dvec3> point(J);
    for (size_t j = 0; j < J; ++j) {
      const size_t o = k * J + j;
      const glm::dquat l(rot[4 * o + 3], rot[4 * o], rot[4 * o + 1], rot[4 * o + 2]);
      const glm::dvec3 t(trans[3 * o], trans[3 * o + 1], trans[3 * o + 2]);
      const int32_t p = rig.parents[j];
      g[j] = p < 0 ? l : g[size_t(p)] * l;
      point[j] = p < 0 ? t : point[size_t(p)] + g[size_t(p)] * t;
      const float* q = &rig.rotations[4 * o];
      const glm::dquat truth(q[3], q[0], q[1], q[2]);
      const glm::dmat3 mg = glm::mat3_cast(g[j]), mt = glm::mat3_cast(truth);
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) worst = std::max(worst, std::fabs(mg[r][c] - mt[r][c]));
      const glm::dvec3 joint(rig.joints[3 * j], rig.joints[3 * j + 1], rig.joints[3 * j + 2]);
      const glm::dvec3 expected = truth * joint + glm::dvec3(rig.translations[3 * o], rig.translations[3 * o + 1], rig.translations[3 * o + 2]);
      for (int c = 0; c < 3; ++c) worst = std::max(worst, std::fabs(point[j][c] - expected[c]));
    }
  }
  EXPECT_LE(worst, 1e-6) << path;
  // It is valid Python.
  const std::string cmd = "python3 -m py_compile '" + path + "'";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
}

TEST(DccScripts, MayaAndBlenderScriptsCarryTheJointsWeightsAndKeys) {
  test::ScratchDir dir;
  const Rig rig = test::chain_rig(20, 5, 7);
  ASSERT_TRUE(write_maya_script(dir / "rig_maya.py", rig));
  ASSERT_TRUE(write_blender_script(dir / "rig_blender.py", rig));
  const std::string maya = test::read_text(dir / "rig_maya.py"), blender = test::read_text(dir / "rig_blender.py");
  expect_script_carries_the_rig(maya, rig, dir / "rig_maya.py");
  expect_script_carries_the_rig(blender, rig, dir / "rig_blender.py");
  // Maya: only maya.cmds and maya.api.OpenMaya; a skinCluster of at most 4 influences; keys.
  EXPECT_NE(maya.find("import maya.cmds as cmds"), std::string::npos);
  EXPECT_EQ(maya.find("pymel"), std::string::npos);
  EXPECT_NE(maya.find("maximumInfluences=4"), std::string::npos);
  EXPECT_NE(maya.find("cmds.setKeyframe"), std::string::npos);
  EXPECT_NE(blender.find("keyframe_insert"), std::string::npos);
  EXPECT_NE(blender.find("\"ARMATURE\""), std::string::npos);
}

TEST(Utf8Text, ReplacesWhatIsNotUtf8ByteByByte) {
  const std::string r = "\xEF\xBF\xBD";  // U+FFFD
  EXPECT_EQ(valid_utf8("plain"), "plain");
  EXPECT_EQ(valid_utf8("\xC3\xA9\xE2\x82\xAC\xF0\x9F\xA6\xB4"), "\xC3\xA9\xE2\x82\xAC\xF0\x9F\xA6\xB4");  // é € 🦴
  EXPECT_EQ(valid_utf8(r), r);
  EXPECT_EQ(valid_utf8("a\xFF" "b"), "a" + r + "b");
  EXPECT_EQ(valid_utf8("\xC0\xAF"), r + r);                // overlong '/'
  EXPECT_EQ(valid_utf8("\xED\xA0\x80"), r + r + r);        // a surrogate
  EXPECT_EQ(valid_utf8("\xF4\x90\x80\x80"), r + r + r + r);  // past U+10FFFF
  EXPECT_EQ(valid_utf8("x\xE2\x82"), "x" + r + r);         // truncated
  EXPECT_EQ(valid_utf8("\x80" "a"), r + "a");              // a stray continuation byte
  size_t at = 0;
  EXPECT_EQ(next_code_point("\xF0\x9F\xA6\xB4", at), 0x1F9B4u);
  EXPECT_EQ(at, 4u);
}

// A rig file's names are arbitrary bytes. The scripts embed them in a raw triple-quoted Python
// string: a name holding three single quotes used to end it, and the rest of the name ran as
// Python in the artist's Maya or Blender. Names that are not UTF-8 made the scripts unreadable to
// Python and made the glTF export throw through its API (ossify export aborted).
TEST(DccScripts, NamesCannotBreakOutOfTheScriptsOrTheGltf) {
  test::ScratchDir dir;
  Rig rig = test::chain_rig(6, 4, 4);
  const std::string injection = "x'''); __import__('os').system('echo INJECTED'); r'''";
  rig.bone_names = {injection, "bad\xFF\xFE utf8", "\xC3\xA9\xF0\x9F\xA6\xB4", "quote\" back\\slash\nnewline"};
  rig.source_name = "src'''name";
  const std::vector<std::string> expected = {injection, "bad\xEF\xBF\xBD\xEF\xBF\xBD utf8", rig.bone_names[2], rig.bone_names[3]};
  ASSERT_TRUE(write_maya_script(dir / "rig_maya.py", rig));
  ASSERT_TRUE(write_blender_script(dir / "rig_blender.py", rig));
  for (const char* name : {"rig_maya.py", "rig_blender.py"}) {
    const std::string script = test::read_text(dir / name);
    const size_t a = script.find("json.loads(r'''"), b = script.find("''')\n# --- ossify data end ---");
    ASSERT_NE(a, std::string::npos);
    ASSERT_NE(b, std::string::npos);
    const std::string data = script.substr(a + 15, b - a - 15);
    EXPECT_EQ(data.find("'''"), std::string::npos) << name << ": the data ends early";
    EXPECT_TRUE(std::all_of(data.begin(), data.end(), [](char c) { return static_cast<unsigned char>(c) < 0x80; }))
        << name << ": the data is not ASCII";
    const auto d = script_data(script);
    ASSERT_FALSE(d.is_null());
    EXPECT_EQ(d["name"].get<std::string>(), rig.source_name);
    EXPECT_EQ(d["joints"]["names"].get<std::vector<std::string>>(), expected) << name;
    const std::string cmd = "python3 -m py_compile '" + std::string(dir / name) + "'";
    EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  }
  for (bool binary : {true, false}) {
    auto bytes = export_gltf(rig, binary);
    ASSERT_TRUE(bytes) << bytes.message();
    const std::string path = dir / (binary ? "rig.glb" : "rig.gltf");
    ASSERT_TRUE(write_file_atomic(path, *bytes));
    auto baked = bake_gltf(path);
    ASSERT_TRUE(baked) << baked.message();
    EXPECT_EQ(baked->reference.joint_names, expected);
  }
}

}  // namespace
}  // namespace ossify
