// The source's look through the exports: a rig keeps the link to the file it came from, and the
// glTF and the scripts carry that file's texture coordinates, normals, materials and images.
#include <gtest/gtest.h>
#include <tiny_gltf.h>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <set>

#include "ossify/formats/dcc_scripts.h"
#include "ossify/formats/gltf_export.h"
#include "ossify/formats/load_animation.h"
#include "ossify/formats/obj_mesh.h"
#include "ossify/formats/rig_file.h"
#include "ossify/formats/source_look.h"
#include "test_support.h"

namespace fs = std::filesystem;

namespace ossify {
namespace {

// A 2 x 2 red PNG, for OBJ materials.
constexpr uint8_t kPng[] = {
    0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x48, 0x44, 0x52, 0x00, 0x00, 0x00,
    0x02, 0x00, 0x00, 0x00, 0x02, 0x08, 0x02, 0x00, 0x00, 0x00, 0xfd, 0xd4, 0x9a, 0x73, 0x00, 0x00, 0x00, 0x10, 0x49,
    0x44, 0x41, 0x54, 0x78, 0x9c, 0x63, 0x38, 0xa1, 0x21, 0x07, 0x44, 0x0c, 0x10, 0x0a, 0x00, 0x20, 0x3e, 0x04, 0x39,
    0xa5, 0x35, 0x35, 0xc9, 0x00, 0x00, 0x00, 0x00, 0x49, 0x45, 0x4e, 0x44, 0xae, 0x42, 0x60, 0x82};

// A rig over `a`'s rest mesh, with `a`'s link: two bones, each vertex weighted by its height, one
// frame at rest. Enough to carry a skin whose every weight is checkable.
Rig rig_over(const MeshAnimation& a) {
  Rig rig;
  const size_t V = a.vertex_count();
  rig.rest_positions = a.rest;
  rig.triangles = a.triangles;
  double lo[3], hi[3];
  bounding_box(a.rest, lo, hi);
  for (size_t i = 0; i < V; ++i) {
    const float w = float((a.rest[3 * i + 1] - lo[1]) / std::max(1e-9, hi[1] - lo[1]));
    rig.skin_bones.insert(rig.skin_bones.end(), {0, 1, 0, 0});
    rig.skin_weights.insert(rig.skin_weights.end(), {1.0f - w, w, 0.0f, 0.0f});
  }
  rig.parents = {-1, 0};
  rig.joints = {0, 0, 0, 0, float(hi[1]), 0};
  rig.bone_names = {"root", "top"};
  rig.rotations = {0, 0, 0, 1, 0, 0, 0, 1};
  rig.translations = {0, 0, 0, 0, 0, 0};
  rig.source_name = a.name;
  rig.source = a.source;
  return rig;
}

tinygltf::Model load(const std::string& path, bool binary) {
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader([](tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int,
                           void*) { return true; },
                        nullptr);
  tinygltf::Model m;
  std::string err, warn;
  const bool ok = binary ? loader.LoadBinaryFromFile(&m, &err, &warn, path) : loader.LoadASCIIFromFile(&m, &err, &warn, path);
  EXPECT_TRUE(ok) << path << ": " << err;
  return m;
}

// The accessor's elements as floats (normalised integers mapped to [0, 1]).
std::vector<float> floats(const tinygltf::Model& m, int index) {
  const tinygltf::Accessor& a = m.accessors[size_t(index)];
  const tinygltf::BufferView& v = m.bufferViews[size_t(a.bufferView)];
  const int comps = tinygltf::GetNumComponentsInType(uint32_t(a.type));
  const int csize = tinygltf::GetComponentSizeInBytes(uint32_t(a.componentType));
  const size_t stride = v.byteStride ? v.byteStride : size_t(comps * csize);
  const uint8_t* base = m.buffers[size_t(v.buffer)].data.data() + v.byteOffset + a.byteOffset;
  std::vector<float> out;
  for (size_t e = 0; e < a.count; ++e)
    for (int c = 0; c < comps; ++c) {
      const uint8_t* p = base + e * stride + size_t(c * csize);
      switch (a.componentType) {
        case TINYGLTF_COMPONENT_TYPE_FLOAT: { float f; std::memcpy(&f, p, 4); out.push_back(f); break; }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: { uint16_t u; std::memcpy(&u, p, 2); out.push_back(a.normalized ? float(u / 65535.0) : float(u)); break; }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: out.push_back(a.normalized ? float(p[0] / 255.0) : float(p[0])); break;
        default: { uint32_t u; std::memcpy(&u, p, 4); out.push_back(float(u)); break; }
      }
    }
  return out;
}

std::vector<uint8_t> image_bytes(const tinygltf::Model& m, int image) {
  const tinygltf::BufferView& v = m.bufferViews[size_t(m.images[size_t(image)].bufferView)];
  const auto& b = m.buffers[size_t(v.buffer)].data;
  return {b.begin() + std::ptrdiff_t(v.byteOffset), b.begin() + std::ptrdiff_t(v.byteOffset + v.byteLength)};
}

// The export's weights of every exported vertex, in order, against the rig's weights of the rig
// vertex the link maps it to.
void expect_skin_follows_the_link(const tinygltf::Model& out, const Rig& rig, const SourceLink& link) {
  size_t s = 0;
  std::set<int> seen;  // primitives may share one vertex buffer (an OBJ's materials do)
  for (const auto& mesh : out.meshes)
    for (const auto& prim : mesh.primitives) {
      if (!seen.insert(prim.attributes.at("WEIGHTS_0")).second) continue;
      const std::vector<float> w = floats(out, prim.attributes.at("WEIGHTS_0"));
      const std::vector<float> j = floats(out, prim.attributes.at("JOINTS_0"));
      for (size_t v = 0; v < w.size() / 4; ++v, ++s) {
        const size_t i = link.rig_vertex(s);
        for (size_t k = 0; k < 4; ++k) {
          if (rig.skin_weights[4 * i + k] == 0) continue;
          EXPECT_NEAR(w[4 * v + k], rig.skin_weights[4 * i + k], 2e-5) << "source vertex " << s;
          EXPECT_EQ(j[4 * v + k], float(rig.skin_bones[4 * i + k])) << "source vertex " << s;
        }
      }
    }
  EXPECT_EQ(s, link.source_vertex_count(rig.vertex_count()));
}

// Each exported primitive's attribute `name` equals the source's, element for element.
void expect_attribute_equal(const tinygltf::Model& src, const tinygltf::Model& out, const std::string& name) {
  ASSERT_EQ(src.meshes.size(), out.meshes.size());
  for (size_t mi = 0; mi < src.meshes.size(); ++mi) {
    ASSERT_EQ(src.meshes[mi].primitives.size(), out.meshes[mi].primitives.size());
    for (size_t p = 0; p < src.meshes[mi].primitives.size(); ++p) {
      const auto& a = src.meshes[mi].primitives[p].attributes;
      const auto& b = out.meshes[mi].primitives[p].attributes;
      ASSERT_TRUE(a.count(name) && b.count(name)) << name;
      EXPECT_EQ(floats(src, a.at(name)), floats(out, b.at(name))) << name << " of primitive " << p;
    }
  }
}

TEST(SourceLook, GltfSourceKeepsItsAttributesMaterialsAndImagesVertexForVertex) {
  const std::string source = test::bundled_cesium_man();
  auto anim = load_mesh_animation(source);
  ASSERT_TRUE(anim) << anim.message();
  ASSERT_FALSE(anim->source.empty());
  EXPECT_EQ(anim->source.parts.size(), 1u);
  EXPECT_TRUE(anim->source.vertices.empty()) << "a glTF read without welding is its own vertex order";
  const Rig rig = rig_over(*anim);
  auto look = read_source_look(source, rig.source, rig);
  ASSERT_TRUE(look) << look.message();
  test::ScratchDir dir;
  for (const std::string name : {"look.glb", "look.gltf"}) {
    ASSERT_TRUE(write_gltf(dir / name, rig, &*look));
    const tinygltf::Model src = load(source, true), out = load(dir / name, name == "look.glb");
    expect_attribute_equal(src, out, "TEXCOORD_0");
    expect_attribute_equal(src, out, "NORMAL");
    expect_attribute_equal(src, out, "POSITION");
    expect_skin_follows_the_link(out, rig, rig.source);
    ASSERT_EQ(out.materials.size(), src.materials.size());
    EXPECT_EQ(out.materials[0].name, src.materials[0].name);
    ASSERT_EQ(out.images.size(), 1u);
    EXPECT_EQ(out.images[0].mimeType, "image/png");
    EXPECT_EQ(image_bytes(out, 0), image_bytes(src, 0)) << "the texture, byte for byte";
    EXPECT_EQ(out.meshes[0].primitives[0].material, src.meshes[0].primitives[0].material);
    EXPECT_TRUE(out.meshes[0].primitives[0].targets.empty());
  }
  // Without the look: the bare mesh, as before.
  ASSERT_TRUE(write_gltf(dir / "bare.glb", rig));
  const tinygltf::Model bare = load(dir / "bare.glb", true);
  EXPECT_EQ(bare.meshes[0].primitives[0].attributes.count("TEXCOORD_0"), 0u);
  EXPECT_TRUE(bare.images.empty());
}

TEST(SourceLook, AWeldedInputMapsEverySourceVertexBackToTheVertexItBecame) {
  const std::string source = test::bundled_cesium_man();
  LoadOptions o;
  o.weld = true;
  auto anim = load_mesh_animation(source, o);
  ASSERT_TRUE(anim) << anim.message();
  ASSERT_EQ(anim->source.vertices.size(), 3273u) << "every source vertex is mapped";
  ASSERT_LT(anim->vertex_count(), 3273u) << "CesiumMan's seams weld";
  const Rig rig = rig_over(*anim);
  // Through the rig file: the link comes back exactly.
  auto bytes = encode_rig_file(rig);
  ASSERT_TRUE(bytes) << bytes.message();
  auto stored = load_rig(*bytes);
  ASSERT_TRUE(stored) << stored.message();
  EXPECT_EQ(stored->source, rig.source);
  auto look = read_source_look(source, stored->source, *stored);
  ASSERT_TRUE(look) << look.message();
  test::ScratchDir dir;
  ASSERT_TRUE(write_gltf(dir / "welded.glb", *stored, &*look));
  const tinygltf::Model src = load(source, true), out = load(dir / "welded.glb", true);
  expect_attribute_equal(src, out, "TEXCOORD_0");
  expect_skin_follows_the_link(out, *stored, stored->source);
  // What a game does with the link: skin its own vertex buffer with the expanded influences.
  std::vector<float> weights(4 * 3273);
  to_source_order<float>(stored->source, stored->skin_weights, 4, weights);
  for (size_t s = 0; s < 3273; ++s)
    EXPECT_EQ(weights[4 * s + 1], stored->skin_weights[4 * size_t(stored->source.vertices[s]) + 1]);
}

// A glTF whose mesh is not skinned but sits under a rotated, animated node: the bake reads it in
// world space, so the export brings positions, normals and tangents there too (the skinned mesh
// node of the export has no transform of its own), and copies its UVs as they are.
TEST(SourceLook, AnUnskinnedMeshUnderARotatedNodeIsExportedInWorldSpace) {
  tinygltf::Model m;
  m.asset.version = "2.0";
  m.buffers.resize(1);
  auto add = [&](const std::vector<float>& v, int type, bool bounds) {
    auto& b = m.buffers[0].data;
    tinygltf::BufferView view;
    view.buffer = 0;
    view.byteOffset = b.size();
    view.byteLength = 4 * v.size();
    const auto* bytes = reinterpret_cast<const unsigned char*>(v.data());
    b.insert(b.end(), bytes, bytes + 4 * v.size());
    m.bufferViews.push_back(view);
    tinygltf::Accessor a;
    a.bufferView = int(m.bufferViews.size() - 1);
    a.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
    a.type = type;
    a.count = v.size() / size_t(tinygltf::GetNumComponentsInType(uint32_t(type)));
    if (bounds) a.minValues = {0, 0, 0}, a.maxValues = {1, 1, 0};
    m.accessors.push_back(a);
    return int(m.accessors.size() - 1);
  };
  tinygltf::Primitive prim;
  prim.attributes["POSITION"] = add({0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0}, TINYGLTF_TYPE_VEC3, true);
  prim.attributes["NORMAL"] = add({0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1}, TINYGLTF_TYPE_VEC3, false);
  prim.attributes["TANGENT"] = add({1, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 1}, TINYGLTF_TYPE_VEC4, false);
  prim.attributes["TEXCOORD_0"] = add({0, 0, 1, 0, 0, 1, 1, 1}, TINYGLTF_TYPE_VEC2, false);
  const int times = add({0, 1}, TINYGLTF_TYPE_SCALAR, false);
  m.accessors.back().minValues = {0}, m.accessors.back().maxValues = {1};
  const int moves = add({0, 0, 0, 0, 0, 2}, TINYGLTF_TYPE_VEC3, false);
  std::vector<uint16_t> idx = {0, 1, 2, 2, 1, 3};
  {
    auto& b = m.buffers[0].data;
    tinygltf::BufferView view;
    view.buffer = 0, view.byteOffset = b.size(), view.byteLength = 12;
    const auto* bytes = reinterpret_cast<const unsigned char*>(idx.data());
    b.insert(b.end(), bytes, bytes + 12);
    m.bufferViews.push_back(view);
    tinygltf::Accessor a;
    a.bufferView = int(m.bufferViews.size() - 1), a.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT;
    a.type = TINYGLTF_TYPE_SCALAR, a.count = 6;
    m.accessors.push_back(a);
    prim.indices = int(m.accessors.size() - 1);
  }
  tinygltf::Mesh mesh;
  mesh.primitives.push_back(prim);
  m.meshes.push_back(mesh);
  tinygltf::Node parent, child;
  parent.rotation = {0, 0, std::sqrt(0.5), std::sqrt(0.5)};  // 90° about z
  parent.children = {1};
  child.mesh = 0;
  m.nodes = {parent, child};
  m.scenes.push_back(tinygltf::Scene{});
  m.scenes[0].nodes = {0};
  tinygltf::Animation anim;
  anim.samplers.push_back(tinygltf::AnimationSampler{});
  anim.samplers[0].input = times, anim.samplers[0].output = moves, anim.samplers[0].interpolation = "LINEAR";
  anim.channels.push_back(tinygltf::AnimationChannel{});
  anim.channels[0].sampler = 0, anim.channels[0].target_node = 1, anim.channels[0].target_path = "translation";
  m.animations.push_back(anim);
  test::ScratchDir dir;
  tinygltf::TinyGLTF writer;
  ASSERT_TRUE(writer.WriteGltfSceneToFile(&m, dir / "rotated.gltf", true, true, true, false));

  auto baked = load_mesh_animation(dir / "rotated.gltf");
  ASSERT_TRUE(baked) << baked.message();
  const Rig rig = rig_over(*baked);
  auto look = read_source_look(dir / "rotated.gltf", rig.source, rig);
  ASSERT_TRUE(look) << look.message();
  ASSERT_TRUE(write_gltf(dir / "out.glb", rig, &*look));
  const tinygltf::Model out = load(dir / "out.glb", true);
  const auto& attributes = out.meshes[0].primitives[0].attributes;
  const std::vector<float> p = floats(out, attributes.at("POSITION")), n = floats(out, attributes.at("NORMAL")),
                           t = floats(out, attributes.at("TANGENT")), uv = floats(out, attributes.at("TEXCOORD_0"));
  // The bake's rest: (x, y) → (−y, x); the normal stays +z, the tangent +x turns to +y.
  for (size_t i = 0; i < 12; ++i) EXPECT_NEAR(p[i], baked->rest[i], 1e-6) << "position " << i / 3;
  EXPECT_NEAR(p[3], 0.0f, 1e-6);
  EXPECT_NEAR(p[4], 1.0f, 1e-6) << "vertex 1 (1, 0, 0) under the 90° turn";
  for (size_t v = 0; v < 4; ++v) {
    EXPECT_NEAR(n[3 * v + 2], 1.0f, 1e-6);
    EXPECT_NEAR(t[4 * v], 0.0f, 1e-6);
    EXPECT_NEAR(t[4 * v + 1], 1.0f, 1e-6);
    EXPECT_EQ(t[4 * v + 3], 1.0f) << "the handedness is kept";
  }
  EXPECT_EQ(uv, (std::vector<float>{0, 0, 1, 0, 0, 1, 1, 1}));
  EXPECT_EQ(out.nodes[0].rotation.size(), 0u) << "the exported mesh node has no transform of its own";
}

// An OBJ sequence with texture coordinates, normals and two materials, one textured.
void write_textured_obj(const test::ScratchDir& dir) {
  fs::create_directories(dir / "seq");
  const std::string body =
      "mtllib look.mtl\n"
      "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 0.5 0.25\n"
      "vn 0 0 1\nvn 0 1 0\n"
      "usemtl painted\n"
      "f 1/1/1 2/2/1 3/3/1\n"
      "f 1/1/1 3/3/1 4/4/1\n"
      "usemtl plain\n"
      "f 3/5/2 2/2/2 5/4/2\n";  // vertices 2 and 3 again, with other vt/vn: new buffer vertices
  for (int k = 0; k < 2; ++k) {
    const float z = 0.1f * float(k);
    char v[256];
    std::snprintf(v, sizeof v, "v 0 0 %g\nv 1 0 %g\nv 1 1 %g\nv 0 1 %g\nv 2 0.5 %g\n", z, z, z, z, z);
    test::write_text(dir / ("seq/frame_" + std::to_string(k) + ".obj"), std::string(v) + body);
  }
  test::write_text(dir / "seq/look.mtl",
                   "newmtl painted\nKd 0.8 0.7 0.6\nmap_Kd -bm 1 paint.png\n\nnewmtl plain\nKd 0.1 0.2 0.3\nd 0.5\n");
  test::write_text(dir / "seq/paint.png", std::string(reinterpret_cast<const char*>(kPng), sizeof kPng));
}

TEST(SourceLook, ObjSourceGivesItsCornersMaterialsAndTexture) {
  test::ScratchDir dir;
  write_textured_obj(dir);
  auto anim = load_mesh_animation(dir / "seq");
  ASSERT_TRUE(anim) << anim.message();
  ASSERT_EQ(anim->vertex_count(), 5u);
  // Buffer vertices: (1,1,1) (2,2,1) (3,3,1) (4,4,1) (3,5,2) (2,2,2) (5,4,2).
  ASSERT_EQ(anim->source.vertices, (std::vector<uint32_t>{0, 1, 2, 3, 2, 1, 4}));
  EXPECT_EQ(fs::path(anim->source.path).filename(), "frame_0.obj");
  const Rig rig = rig_over(*anim);
  auto look = read_source_look(anim->source.path, rig.source, rig);
  ASSERT_TRUE(look) << look.message();
  ASSERT_EQ(look->materials.size(), 2u);
  EXPECT_EQ(look->materials[0].name, "painted");
  EXPECT_FLOAT_EQ(look->materials[1].base_color[3], 0.5f);
  ASSERT_EQ(look->images.size(), 1u);
  test::ScratchDir out_dir;
  ASSERT_TRUE(write_gltf(out_dir / "obj.glb", rig, &*look));
  const tinygltf::Model out = load(out_dir / "obj.glb", true);
  ASSERT_EQ(out.meshes.size(), 1u);
  ASSERT_EQ(out.meshes[0].primitives.size(), 2u) << "one primitive per material";
  const auto& prim = out.meshes[0].primitives[0];
  const std::vector<float> uv = floats(out, prim.attributes.at("TEXCOORD_0"));
  // glTF's v runs down: (u, 1 − v) of each corner's vt.
  EXPECT_EQ(uv, (std::vector<float>{0, 1, 1, 1, 1, 0, 0, 0, 0.5f, 0.75f, 1, 1, 0, 0}));
  const std::vector<float> n = floats(out, prim.attributes.at("NORMAL"));
  EXPECT_EQ(std::vector<float>(n.begin() + 12, n.begin() + 15), (std::vector<float>{0, 1, 0}));
  EXPECT_EQ(out.materials[0].name, "painted");
  EXPECT_EQ(out.materials[0].pbrMetallicRoughness.baseColorFactor, (std::vector<double>{0.8f, 0.7f, 0.6f, 1.0}));
  const int tex = out.materials[0].pbrMetallicRoughness.baseColorTexture.index;
  ASSERT_GE(tex, 0);
  EXPECT_EQ(image_bytes(out, out.textures[size_t(tex)].source), std::vector<uint8_t>(std::begin(kPng), std::end(kPng)));
  EXPECT_EQ(out.materials[1].alphaMode, "BLEND");
  expect_skin_follows_the_link(out, rig, rig.source);
  // The scripts: one UV per rig triangle corner (v up again), each face's material, the image.
  auto json = look_json(rig, *look);
  ASSERT_TRUE(json) << json.message();
  const auto d = nlohmann::json::parse(*json);
  ASSERT_EQ(d["uvs"].size(), 18u);
  EXPECT_EQ(d["face_materials"], nlohmann::json::parse("[0, 0, 1]"));
  EXPECT_EQ(d["materials"][0]["image"], 0);
  EXPECT_EQ(d["images"][0]["mime"], "image/png");
  // Rig triangle 2 is (2, 1, 4) with vt 5, 2, 4: (0.5, 0.25), (1, 0), (0, 1).
  EXPECT_EQ(std::vector<float>(d["uvs"].begin() + 12, d["uvs"].end()), (std::vector<float>{0.5f, 0.25f, 1, 0, 0, 1}));
  // Both scripts embed that look, and stay valid Python.
  for (const std::string name : {"maya.py", "blender.py"}) {
    const std::string path = out_dir / name;
    ASSERT_TRUE(name == "maya.py" ? write_maya_script(path, rig, &*look) : write_blender_script(path, rig, &*look));
    const std::string text = test::read_text(path);
    const std::string begin = "DATA = json.loads(r\'\'\'", end = "\'\'\')\n# --- ossify data end ---";
    const size_t a = text.find(begin), b = text.find(end);
    ASSERT_TRUE(a != std::string::npos && b != std::string::npos) << path;
    EXPECT_EQ(nlohmann::json::parse(text.substr(a + begin.size(), b - a - begin.size()))["look"], d) << path;
    EXPECT_EQ(std::system(("python3 -m py_compile '" + path + "'").c_str()), 0) << path;
  }
}

// An OBJ whose every v has one vt and vn (no seams, as the research datasets' v//vn) keeps its v
// order: the rig needs no map, and each vertex takes its own corner's attributes.
TEST(SourceLook, ASeamlessObjKeepsItsVertexOrder) {
  auto mesh = parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\nvn 0 0 1\n"
                        "f 4/4/1 3/3/1 2/2/1\nf 2/2/1 3/3/1 1/1/1\n",
                        "seamless.obj", true);
  ASSERT_TRUE(mesh) << mesh.message();
  const SourceLink link = obj_source_link(*mesh, "seamless.obj");
  EXPECT_TRUE(link.vertices.empty());
  const ObjVertexBuffer b = obj_vertex_buffer(*mesh);
  EXPECT_EQ(b.uv, (std::vector<uint32_t>{0, 1, 2, 3}));
  EXPECT_EQ(b.corners, mesh->triangles);
}

TEST(SourceLook, AnotherMeshOrAChangedFileIsRefusedWithItsName) {
  test::ScratchDir dir;
  write_textured_obj(dir);
  auto anim = load_mesh_animation(dir / "seq");
  ASSERT_TRUE(anim) << anim.message();
  const Rig rig = rig_over(*anim);
  // CesiumMan is not this rig's mesh.
  auto link = link_for(rig, test::bundled_cesium_man());
  ASSERT_TRUE(link) << link.message();
  auto other = read_source_look(test::bundled_cesium_man(), *link, rig);
  ASSERT_FALSE(other);
  EXPECT_NE(other.message().find("CesiumMan.glb"), std::string::npos) << other.message();
  // Unchanged, changed, gone.
  EXPECT_TRUE(source_unchanged(rig.source));
  test::write_text(dir / "seq/frame_0.obj", test::read_text(dir / "seq/frame_0.obj") + "# edited\n");
  Status changed = source_unchanged(rig.source);
  ASSERT_FALSE(changed);
  EXPECT_NE(changed.message().find("changed"), std::string::npos) << changed.message();
  EXPECT_NE(changed.message().find("frame_0.obj"), std::string::npos) << changed.message();
  fs::remove(dir / "seq/frame_0.obj");
  Status gone = source_unchanged(rig.source);
  ASSERT_FALSE(gone);
  EXPECT_NE(gone.message().find("no longer there"), std::string::npos) << gone.message();
  // A face of a rig triangle's vertices in another order is another mesh.
  Rig flipped = rig;
  std::swap(flipped.triangles[0], flipped.triangles[1]);
  test::write_text(dir / "seq/frame_0.obj", test::read_text(dir / "seq/frame_1.obj"));
  auto look = read_source_look(dir / "seq/frame_1.obj", rig.source, flipped);
  ASSERT_FALSE(look);
  EXPECT_NE(look.message().find("triangles are not the rig's"), std::string::npos) << look.message();
}

}  // namespace
}  // namespace ossify
