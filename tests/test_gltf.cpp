// The glTF bake against an evaluation written independently here (GLM matrices, keyframe values
// read straight from the accessors, no interpolation).
#include <tiny_gltf.h>

#include <cmath>
#include <cstring>
#include <glm/glm.hpp>
#include <glm/gtc/quaternion.hpp>
#include <glm/gtc/type_ptr.hpp>

#include "ossify/formats/gltf_bake.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/gltf_export.h"
#include "ossify/formats/load_animation.h"
#include "gltf_sampler_fixture.h"
#include "rig_fixture.h"
#include "test_support.h"

using namespace ossify;
using ossify::test::ScratchDir;
using ossify::test::write_text;

namespace {

bool no_images(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int, void*) { return true; }

tinygltf::Model load(const std::string& path) {
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(no_images, nullptr);
  tinygltf::Model m;
  std::string err, warn;
  bool ok = path.ends_with(".glb") ? loader.LoadBinaryFromFile(&m, &err, &warn, path) : loader.LoadASCIIFromFile(&m, &err, &warn, path);
  EXPECT_TRUE(ok) << err;
  return m;
}

// Element e, component c of an accessor, as double (float, ubyte, ushort; normalised when flagged).
double element(const tinygltf::Model& m, int accessor, size_t e, int c) {
  const auto& a = m.accessors[size_t(accessor)];
  EXPECT_FALSE(a.sparse.isSparse);
  const auto& v = m.bufferViews[size_t(a.bufferView)];
  int comps = tinygltf::GetNumComponentsInType(uint32_t(a.type));
  int csize = tinygltf::GetComponentSizeInBytes(uint32_t(a.componentType));
  size_t stride = v.byteStride ? v.byteStride : size_t(comps * csize);
  const unsigned char* p = m.buffers[size_t(v.buffer)].data.data() + v.byteOffset + a.byteOffset + e * stride + size_t(c * csize);
  switch (a.componentType) {
    case TINYGLTF_COMPONENT_TYPE_FLOAT: { float f; std::memcpy(&f, p, 4); return f; }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return a.normalized ? p[0] / 255.0 : p[0];
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: { uint16_t s; std::memcpy(&s, p, 2); return a.normalized ? s / 65535.0 : s; }
    default: ADD_FAILURE() << "component type " << a.componentType; return 0;
  }
}

// Local matrices of every node at keyframe `key` of animation 0 (every sampler LINEAR, same keys).
std::vector<glm::dmat4> local_at_key(const tinygltf::Model& m, size_t key, std::vector<std::vector<double>>* morph = nullptr) {
  std::vector<glm::dvec3> t(m.nodes.size(), glm::dvec3(0)), s(m.nodes.size(), glm::dvec3(1));
  std::vector<glm::dquat> r(m.nodes.size(), glm::dquat(1, 0, 0, 0));
  std::vector<glm::dmat4> fixed(m.nodes.size(), glm::dmat4(1));
  std::vector<bool> has_matrix(m.nodes.size(), false);
  for (size_t n = 0; n < m.nodes.size(); ++n) {
    const auto& node = m.nodes[n];
    if (node.matrix.size() == 16) { fixed[n] = glm::make_mat4(node.matrix.data()); has_matrix[n] = true; }
    if (node.translation.size() == 3) t[n] = glm::make_vec3(node.translation.data());
    if (node.rotation.size() == 4) r[n] = glm::dquat(node.rotation[3], node.rotation[0], node.rotation[1], node.rotation[2]);
    if (node.scale.size() == 3) s[n] = glm::make_vec3(node.scale.data());
  }
  for (const auto& ch : m.animations[0].channels) {
    const auto& smp = m.animations[0].samplers[size_t(ch.sampler)];
    size_t n = size_t(ch.target_node);
    has_matrix[n] = false;
    if (ch.target_path == "translation") t[n] = {element(m, smp.output, key, 0), element(m, smp.output, key, 1), element(m, smp.output, key, 2)};
    if (ch.target_path == "scale") s[n] = {element(m, smp.output, key, 0), element(m, smp.output, key, 1), element(m, smp.output, key, 2)};
    if (ch.target_path == "rotation")
      r[n] = glm::normalize(glm::dquat(element(m, smp.output, key, 3), element(m, smp.output, key, 0), element(m, smp.output, key, 1),
                                       element(m, smp.output, key, 2)));
    if (ch.target_path == "weights" && morph) {
      size_t count = m.accessors[size_t(smp.output)].count / m.accessors[size_t(smp.input)].count;
      (*morph)[n].resize(count);
      for (size_t w = 0; w < count; ++w) (*morph)[n][w] = element(m, smp.output, key * count + w, 0);
    }
  }
  std::vector<glm::dmat4> local(m.nodes.size());
  for (size_t n = 0; n < m.nodes.size(); ++n)
    local[n] = has_matrix[n] ? fixed[n] : glm::translate(glm::dmat4(1), t[n]) * glm::mat4_cast(r[n]) * glm::scale(glm::dmat4(1), s[n]);
  return local;
}

std::vector<glm::dmat4> world_from_local(const tinygltf::Model& m, const std::vector<glm::dmat4>& local) {
  std::vector<int> parent(m.nodes.size(), -1);
  for (size_t n = 0; n < m.nodes.size(); ++n) for (int c : m.nodes[n].children) parent[size_t(c)] = int(n);
  std::vector<glm::dmat4> world(m.nodes.size());
  for (size_t n = 0; n < m.nodes.size(); ++n) {
    glm::dmat4 w = local[n];
    for (int a = parent[n]; a >= 0; a = parent[size_t(a)]) w = local[size_t(a)] * w;
    world[n] = w;
  }
  return world;
}

double key_time(const tinygltf::Model& m, size_t key) {
  return element(m, m.animations[0].samplers[0].input, key, 0);
}

// Bakes at a rate that puts frame 1 exactly on keyframe `key`, and returns that frame.
MeshAnimation bake_on_key(const std::string& path, const tinygltf::Model& m, size_t key) {
  double t0 = key_time(m, 0), tk = key_time(m, key);
  auto anim = bake_gltf(path, {float(1.0 / (tk - t0)), ""});
  EXPECT_TRUE(anim) << anim.message();
  return anim ? std::move(anim.value()) : MeshAnimation{};
}

// Independent linear-blend skinning of the (single) skinned primitive set at keyframe `key`.
std::vector<glm::dvec3> skin_at_key(const tinygltf::Model& m, size_t key) {
  auto world = world_from_local(m, local_at_key(m, key));
  std::vector<glm::dvec3> out;
  for (const auto& node : m.nodes) {
    if (node.mesh < 0 || node.skin < 0) continue;
    const auto& skin = m.skins[size_t(node.skin)];
    for (const auto& prim : m.meshes[size_t(node.mesh)].primitives) {
      int pos = prim.attributes.at("POSITION"), jo = prim.attributes.at("JOINTS_0"), we = prim.attributes.at("WEIGHTS_0");
      for (size_t v = 0; v < m.accessors[size_t(pos)].count; ++v) {
        glm::dvec4 p(element(m, pos, v, 0), element(m, pos, v, 1), element(m, pos, v, 2), 1);
        glm::dvec3 acc(0);
        for (int s = 0; s < 4; ++s) {
          double w = element(m, we, v, s);
          size_t j = size_t(element(m, jo, v, s));
          glm::dmat4 ibm(1);
          if (skin.inverseBindMatrices >= 0)
            for (int c = 0; c < 16; ++c) ibm[c / 4][c % 4] = element(m, skin.inverseBindMatrices, j, c);
          acc += w * glm::dvec3(world[size_t(skin.joints[j])] * ibm * p);
        }
        out.push_back(acc);
      }
    }
  }
  return out;
}

double max_diff(const MeshAnimation& a, size_t frame, const std::vector<glm::dvec3>& expected) {
  EXPECT_EQ(a.vertex_count(), expected.size());
  double worst = 0;
  for (size_t i = 0; i < expected.size() && i < a.vertex_count(); ++i)
    for (int c = 0; c < 3; ++c) worst = std::max(worst, std::fabs(double(a.frame(frame)[3 * i + size_t(c)]) - expected[i][c]));
  return worst;
}

}  // namespace

TEST(GltfData, SimpleSkinMatchesIndependentSkinningAtKeyframes) {
  OSSIFY_REQUIRE_DATA(path, "gltf-SimpleSkin/SimpleSkin.gltf", false);
  tinygltf::Model m = load(path);
  for (size_t key : {size_t(3), size_t(7)}) {
    MeshAnimation a = bake_on_key(path, m, key);
    ASSERT_GE(a.frame_count(), 2u);
    EXPECT_LT(max_diff(a, 1, skin_at_key(m, key)), 1e-5) << "key " << key;
  }
  auto a = bake_gltf(path);
  ASSERT_TRUE(a);
  EXPECT_EQ(a->vertex_count(), 10u);
  EXPECT_EQ(a->triangle_count(), 8u);
  EXPECT_EQ(a->reference.parents, (std::vector<int32_t>{-1, 0}));
}

TEST(GltfData, CesiumManMatchesIndependentSkinningAtKeyframes) {
  const std::string path = ::ossify::test::bundled_cesium_man();
  tinygltf::Model m = load(path);
  for (size_t key : {size_t(10), size_t(31)}) {
    MeshAnimation a = bake_on_key(path, m, key);
    ASSERT_GE(a.frame_count(), 2u);
    double diag = bounding_box_diagonal(a.rest);
    EXPECT_LT(max_diff(a, 1, skin_at_key(m, key)), 1e-5 * diag) << "key " << key;
  }
  auto a = bake_gltf(path);
  ASSERT_TRUE(a);
  EXPECT_EQ(a->vertex_count(), 3273u);
  EXPECT_EQ(a->triangle_count(), 4672u);
  // The authored skeleton is kept: 19 joints, one root, weights normalised.
  ASSERT_EQ(a->reference.parents.size(), 19u);
  EXPECT_EQ(std::count(a->reference.parents.begin(), a->reference.parents.end(), -1), 1);
  for (size_t i = 0; i < a->vertex_count(); ++i) {
    float s = 0;
    for (int k = 0; k < 4; ++k) s += a->reference.vertex_weights[4 * i + size_t(k)];
    ASSERT_NEAR(s, 1.0f, 1e-5f);
  }
}

TEST(GltfData, MorphStressTestAppliesMorphWeights) {
  OSSIFY_REQUIRE_DATA(path, "gltf-MorphStressTest/MorphStressTest.gltf", false);
  tinygltf::Model m = load(path);
  // Pick a key where some morph weight is non-zero and evaluate base + sum(w * target) here.
  size_t key = 20;
  MeshAnimation a = bake_on_key(path, m, key);
  ASSERT_GE(a.frame_count(), 2u);
  std::vector<std::vector<double>> morph(m.nodes.size());
  auto world = world_from_local(m, local_at_key(m, key, &morph));
  std::vector<glm::dvec3> expected;
  double weight_sum = 0;
  for (size_t n = 0; n < m.nodes.size(); ++n) {
    const auto& node = m.nodes[n];
    if (node.mesh < 0) continue;
    std::vector<double> w = morph[n].empty() ? m.meshes[size_t(node.mesh)].weights : morph[n];
    for (double x : w) weight_sum += std::fabs(x);
    for (const auto& prim : m.meshes[size_t(node.mesh)].primitives) {
      int pos = prim.attributes.at("POSITION");
      for (size_t v = 0; v < m.accessors[size_t(pos)].count; ++v) {
        glm::dvec3 p(element(m, pos, v, 0), element(m, pos, v, 1), element(m, pos, v, 2));
        for (size_t t = 0; t < prim.targets.size() && t < w.size(); ++t) {
          int d = prim.targets[t].at("POSITION");
          p += w[t] * glm::dvec3(element(m, d, v, 0), element(m, d, v, 1), element(m, d, v, 2));
        }
        expected.push_back(glm::dvec3(world[n] * glm::dvec4(p, 1)));
      }
    }
  }
  ASSERT_GT(weight_sum, 0.1) << "key " << key << " has no active morph weight; pick another";
  double diag = bounding_box_diagonal(a.rest);
  EXPECT_LT(max_diff(a, 1, expected), 1e-5 * diag);
  // And the frame really moved away from the rest pose.
  double moved = 0;
  for (size_t n = 0; n < a.rest.size(); ++n) moved = std::max(moved, std::fabs(double(a.frame(1)[n]) - a.rest[n]));
  EXPECT_GT(moved, 1e-3 * diag);
  EXPECT_TRUE(a.reference.parents.empty());
}

TEST(GltfData, FoxClipsByNameAndIndex) {
  OSSIFY_REQUIRE_DATA(path, "gltf-Fox/Fox.glb", false);
  auto clips = list_gltf_clips(path);
  ASSERT_TRUE(clips) << clips.message();
  EXPECT_EQ(*clips, (std::vector<std::string>{"Survey", "Walk", "Run"}));
  auto walk = bake_gltf(path, {30, "Walk"});
  auto one = bake_gltf(path, {30, "1"});
  ASSERT_TRUE(walk && one);
  EXPECT_EQ(walk->frames, one->frames);
  EXPECT_EQ(walk->name, "Fox:Walk");
  auto bad = bake_gltf(path, {30, "Dance"});
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.message().find("Fox.glb"), std::string::npos);
  EXPECT_NE(bad.message().find("Survey"), std::string::npos) << bad.message();
}

TEST(Gltf, RejectsBrokenFilesNamingThem) {
  ScratchDir dir;
  write_text(dir / "broken.gltf", "{ \"asset\": { \"version\": \"2.0\" }, \"meshes\": [ ");
  auto r = bake_gltf(dir / "broken.gltf");
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("broken.gltf"), std::string::npos);
  write_text(dir / "static.gltf", "{ \"asset\": { \"version\": \"2.0\" } }");
  r = bake_gltf(dir / "static.gltf");
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("no animation"), std::string::npos) << r.message();
  r = bake_gltf(dir / "missing.glb");
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("missing.glb"), std::string::npos);
}

// Finite inputs can still bake to positions a float cannot hold: a joint scaled by 1e300 puts every
// skinned vertex at infinity. The fuzzer found this (fuzz_input_readers); the encoder would have
// fitted bones to infinities. The file is rejected, naming it and the frame.
TEST(Gltf, RejectsPosesThatOverflowAFloat) {
  auto bytes = export_gltf(test::chain_rig(6, 3, 4), false);
  ASSERT_TRUE(bytes) << bytes.message();
  std::string json(bytes->begin(), bytes->end());
  const std::string joint = "\"bone_0\"";  // the first joint node's name
  const size_t at = json.find(joint);
  ASSERT_NE(at, std::string::npos) << json.substr(0, 400);
  ScratchDir dir;
  write_text(dir / "fine.gltf", json);
  ASSERT_TRUE(bake_gltf(dir / "fine.gltf"));
  json.insert(at + joint.size(), ",\"scale\":[1e300,1e300,1e300]");
  write_text(dir / "huge.gltf", json);
  auto r = bake_gltf(dir / "huge.gltf");
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("huge.gltf"), std::string::npos) << r.message();
  EXPECT_NE(r.message().find("NaN or Inf in frame 0"), std::string::npos) << r.message();
}

// One triangle whose node moves over key times 0 and `end` s: `stem`.gltf in `dir`, its buffer in
// `stem`.bin beside it. Returns the .gltf path.
std::string write_moving_triangle(const ScratchDir& dir, const std::string& stem, float end) {
  const std::vector<float> data = {0, 0, 0, 1, 0, 0, 0, 1, 0,  // positions
                                   0, end,                     // key times
                                   0, 0, 0, 1, 0, 0};          // translations
  EXPECT_TRUE(write_file_atomic(dir / (stem + ".bin"),
                                std::span(reinterpret_cast<const uint8_t*>(data.data()), data.size() * sizeof(float))));
  char max_time[32];
  std::snprintf(max_time, sizeof max_time, "%.9g", double(end));
  write_text(dir / (stem + ".gltf"), R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],
    "meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],
    "buffers":[{"byteLength":68,"uri":")" + stem + R"(.bin"}],
    "bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":36},{"buffer":0,"byteOffset":36,"byteLength":8},
                   {"buffer":0,"byteOffset":44,"byteLength":24}],
    "accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]},
                 {"bufferView":1,"componentType":5126,"count":2,"type":"SCALAR","min":[0],"max":[)" + std::string(max_time) + R"(]},
                 {"bufferView":2,"componentType":5126,"count":2,"type":"VEC3"}],
    "animations":[{"samplers":[{"input":1,"output":2}],"channels":[{"sampler":0,"target":{"node":0,"path":"translation"}}]}]})");
  return dir / (stem + ".gltf");
}

// A clip's frame count is checked before it becomes an integer: a fuzzed clip of 9e33 s overflowed
// the conversion (undefined behaviour, found by fuzz_input_readers under UBSan) before the
// 1,000,000-frame check ran.
TEST(Gltf, RejectsClipsTooLongToBakeBeforeCountingTheirFrames) {
  ScratchDir dir;
  auto r = bake_gltf(write_moving_triangle(dir, "long", 1e30f));
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("long.gltf: clip is too long to bake"), std::string::npos) << r.message();
  auto ok = bake_gltf(write_moving_triangle(dir, "short", 1.0f));
  ASSERT_TRUE(ok) << ok.message();
  EXPECT_EQ(ok->frame_count(), 31u);  // 0 .. 1 s at 30 fps
}

namespace {

// glTF 2.0's sampler formulas (§3.11.2.4 and Appendix C), evaluated here from the fixture's key
// arrays: STEP holds key i on [t_i, t_i+1); LINEAR lerps translations and slerps rotations;
// CUBICSPLINE is the Hermite spline with tangents scaled by the key interval, rotations then
// normalised. Writes the translation (3) and rotation (4) at time t.
void spec_sample(const test::SampledTriangle& s, double t, double tr[3], double q[4]) {
  const size_t keys = s.times.size();
  const bool cubic = s.interpolation == "CUBICSPLINE";
  auto value = [&](const std::vector<float>& v, size_t w, size_t k, size_t part) {  // part: 0 in, 1 value, 2 out
    return &v[cubic ? (3 * k + part) * w : k * w];
  };
  auto eval = [&](const std::vector<float>& v, size_t w, double* out, bool rotation) {
    if (t <= s.times.front() || t >= s.times.back()) {
      const size_t k = t <= s.times.front() ? 0 : keys - 1;
      for (size_t c = 0; c < w; ++c) out[c] = value(v, w, k, 1)[c];
      return;
    }
    size_t i = 0;
    while (!(t >= s.times[i] && t < s.times[i + 1])) ++i;
    const double td = double(s.times[i + 1]) - s.times[i], u = (t - s.times[i]) / td;
    const float* a = value(v, w, i, 1);
    const float* b = value(v, w, i + 1, 1);
    if (s.interpolation == "STEP") {
      for (size_t c = 0; c < w; ++c) out[c] = a[c];
    } else if (s.interpolation == "LINEAR" && rotation) {
      double d = 0;
      for (size_t c = 0; c < 4; ++c) d += double(a[c]) * b[c];
      const double sign = d < 0 ? -1 : 1, th = std::acos(std::min(1.0, std::fabs(d)));
      const double wa = std::sin((1 - u) * th) / std::sin(th), wb = sign * std::sin(u * th) / std::sin(th);
      for (size_t c = 0; c < 4; ++c) out[c] = wa * a[c] + wb * b[c];
    } else if (s.interpolation == "LINEAR") {
      for (size_t c = 0; c < w; ++c) out[c] = (1 - u) * a[c] + u * b[c];
    } else {
      const float* out_tangent = value(v, w, i, 2);
      const float* in_tangent = value(v, w, i + 1, 0);
      const double u2 = u * u, u3 = u2 * u;
      for (size_t c = 0; c < w; ++c)
        out[c] = (2 * u3 - 3 * u2 + 1) * a[c] + td * (u3 - 2 * u2 + u) * out_tangent[c] + (-2 * u3 + 3 * u2) * b[c] +
                 td * (u3 - u2) * in_tangent[c];
      if (rotation) {
        const double n = std::sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2] + out[3] * out[3]);
        for (size_t c = 0; c < 4; ++c) out[c] /= n;
      }
    }
  };
  eval(s.translations, 3, tr, false);
  eval(s.rotations, 4, q, true);
}

}  // namespace

// Each sampler baked at rates off the key grid (keys at 0, 0.4, 1.0, 1.7 s; frames every 1/7 and
// 1/30 s), every vertex of every frame against the specification's formulas at 1e-5.
TEST(Gltf, EverySamplerBakesBetweenKeysAsTheSpecificationSays) {
  ScratchDir dir;
  for (const char* interpolation : {"STEP", "LINEAR", "CUBICSPLINE"}) {
    const test::SampledTriangle s = test::sampled_triangle(interpolation);
    const std::string path = dir / (std::string(interpolation) + ".gltf");
    write_text(path, s.gltf);
    for (float fps : {7.0f, 30.0f}) {
      GltfBakeOptions o;
      o.fps = fps;
      auto a = bake_gltf(path, o);
      ASSERT_TRUE(a) << a.message();
      ASSERT_EQ(a->frame_count(), size_t(std::floor(1.7 * fps + 1e-3)) + 1) << interpolation;
      double worst = 0;
      for (size_t k = 0; k < a->frame_count(); ++k) {
        const double t = std::min(1.7, double(k) / fps);
        double tr[3], q[4];
        spec_sample(s, t, tr, q);
        const glm::dquat r(q[3], q[0], q[1], q[2]);
        for (size_t i = 0; i < 3; ++i) {
          const glm::dvec3 p = r * glm::dvec3(s.positions[3 * i], s.positions[3 * i + 1], s.positions[3 * i + 2]) +
                               glm::dvec3(tr[0], tr[1], tr[2]);
          for (int c = 0; c < 3; ++c) worst = std::max(worst, std::fabs(double(a->frame(k)[3 * i + size_t(c)]) - p[c]));
        }
      }
      EXPECT_LE(worst, 1e-5) << interpolation << " at " << fps << " fps";
    }
  }
  // The fixture tells the samplers apart: between keys, STEP and CUBICSPLINE differ from LINEAR.
  double t1[3], q1[4], t2[3], q2[4], t3[3], q3[4];
  spec_sample(test::sampled_triangle("STEP"), 0.7, t1, q1);
  spec_sample(test::sampled_triangle("LINEAR"), 0.7, t2, q2);
  spec_sample(test::sampled_triangle("CUBICSPLINE"), 0.7, t3, q3);
  EXPECT_GT(std::fabs(t1[0] - t2[0]), 0.1);
  EXPECT_GT(std::fabs(t3[1] - t2[1]) + std::fabs(q3[0] - q2[0]), 1e-3);
}
