#include "ossify/formats/gltf_export.h"

#include <tiny_gltf.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <exception>
#include <filesystem>
#include <map>
#include <sstream>

#include "gltf_access.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/rig_file.h"
#include "ossify/formats/rig_pose.h"
#include "ossify/formats/skin_unorm16.h"
#include "ossify/formats/utf8_text.h"

namespace ossify {
namespace {

// Appends raw bytes to the single buffer as a new buffer view (4-byte aligned) and returns its index.
int add_view(tinygltf::Model& m, const void* data, size_t bytes, int target) {
  auto& buf = m.buffers[0].data;
  while (buf.size() % 4) buf.push_back(0);
  tinygltf::BufferView v;
  v.buffer = 0;
  v.byteOffset = buf.size();
  v.byteLength = bytes;
  v.target = target;
  const auto* p = static_cast<const unsigned char*>(data);
  buf.insert(buf.end(), p, p + bytes);
  m.bufferViews.push_back(v);
  return int(m.bufferViews.size() - 1);
}

int add_accessor(tinygltf::Model& m, int view, int component, int type, size_t count, bool normalized = false,
                 std::vector<double> min = {}, std::vector<double> max = {}) {
  tinygltf::Accessor a;
  a.bufferView = view;
  a.componentType = component;
  a.type = type;
  a.count = count;
  a.normalized = normalized;
  a.minValues = std::move(min);
  a.maxValues = std::move(max);
  m.accessors.push_back(a);
  return int(m.accessors.size() - 1);
}

// Area-weighted vertex normals; a vertex on no (non-degenerate) triangle gets +y, so that every
// normal is unit as the specification requires.
std::vector<float> vertex_normals(const Rig& rig) {
  const size_t V = rig.vertex_count();
  std::vector<double> n(3 * V, 0.0);
  const float* p = rig.rest_positions.data();
  for (size_t t = 0; t < rig.triangle_count(); ++t) {
    const uint32_t a = rig.triangles[3 * t], b = rig.triangles[3 * t + 1], c = rig.triangles[3 * t + 2];
    double e1[3], e2[3];
    for (int k = 0; k < 3; ++k) e1[k] = double(p[3 * b + uint32_t(k)]) - p[3 * a + uint32_t(k)], e2[k] = double(p[3 * c + uint32_t(k)]) - p[3 * a + uint32_t(k)];
    const double cr[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
    for (uint32_t v : {a, b, c})
      for (int k = 0; k < 3; ++k) n[3 * v + uint32_t(k)] += cr[k];
  }
  std::vector<float> out(3 * V);
  for (size_t i = 0; i < V; ++i) {
    const double len = std::sqrt(n[3 * i] * n[3 * i] + n[3 * i + 1] * n[3 * i + 1] + n[3 * i + 2] * n[3 * i + 2]);
    for (int k = 0; k < 3; ++k) out[3 * i + size_t(k)] = len > 1e-30 ? float(n[3 * i + size_t(k)] / len) : (k == 1 ? 1.0f : 0.0f);
  }
  return out;
}

// Encodes `values` (count × comps) as accessor `like` stores them (component type, type,
// normalisation): lossless for every type glTF has. Vertex attributes whose element is not a
// multiple of 4 bytes are padded to it with a byte stride, as the specification requires.
int put_like(tinygltf::Model& m, const std::vector<double>& values, const tinygltf::Accessor& like, size_t count,
             int target) {
  const int comps = tinygltf::GetNumComponentsInType(uint32_t(like.type));
  const int csize = tinygltf::GetComponentSizeInBytes(uint32_t(like.componentType));
  const size_t elem = size_t(comps * csize);
  const size_t stride = target == TINYGLTF_TARGET_ARRAY_BUFFER ? (elem + 3) / 4 * 4 : elem;
  std::vector<uint8_t> bytes(stride * count, 0);
  for (size_t e = 0; e < count; ++e)
    for (int c = 0; c < comps; ++c) {
      const double v = values[e * size_t(comps) + size_t(c)];
      uint8_t* out = &bytes[e * stride + size_t(c * csize)];
      auto put = [&](auto x) { std::memcpy(out, &x, sizeof x); };
      auto scaled = [&](double max) { return like.normalized ? std::round(v * max) : std::round(v); };
      switch (like.componentType) {
        case TINYGLTF_COMPONENT_TYPE_FLOAT: put(float(v)); break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: put(uint8_t(scaled(255))); break;
        case TINYGLTF_COMPONENT_TYPE_BYTE: put(int8_t(scaled(127))); break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: put(uint16_t(scaled(65535))); break;
        case TINYGLTF_COMPONENT_TYPE_SHORT: put(int16_t(scaled(32767))); break;
        default: put(uint32_t(v)); break;
      }
    }
  const int view = add_view(m, bytes.data(), bytes.size(), target);
  if (stride != elem) m.bufferViews[size_t(view)].byteStride = stride;
  return add_accessor(m, view, like.componentType, like.type, count, like.normalized);
}

int put_floats(tinygltf::Model& m, const float* data, size_t count, int type, bool bounds) {
  const int comps = tinygltf::GetNumComponentsInType(uint32_t(type));
  std::vector<double> lo, hi;
  if (bounds) {
    lo.assign(size_t(comps), 1e300), hi.assign(size_t(comps), -1e300);
    for (size_t e = 0; e < count; ++e)
      for (int c = 0; c < comps; ++c)
        lo[size_t(c)] = std::min(lo[size_t(c)], double(data[e * size_t(comps) + size_t(c)])),
        hi[size_t(c)] = std::max(hi[size_t(c)], double(data[e * size_t(comps) + size_t(c)]));
  }
  return add_accessor(m, add_view(m, data, 4 * size_t(comps) * count, TINYGLTF_TARGET_ARRAY_BUFFER),
                      TINYGLTF_COMPONENT_TYPE_FLOAT, type, count, false, lo, hi);
}

// JOINTS_0 and WEIGHTS_0 of source vertices [first, first + count): each the skin of its rig vertex.
void put_skin(tinygltf::Model& m, const Rig& rig, const SourceLink& link, size_t first, size_t count,
              std::map<std::string, int>& attributes) {
  std::vector<uint16_t> rig_weights(4 * rig.vertex_count());
  weights_to_unorm16(rig.skin_weights, rig_weights);
  std::vector<uint16_t> weights(4 * count), joints(4 * count);
  for (size_t s = 0; s < count; ++s) {
    const size_t i = link.rig_vertex(first + s);
    for (size_t k = 0; k < 4; ++k) {
      weights[4 * s + k] = rig_weights[4 * i + k];
      // Unused slots name joint 0 with weight 0, as the specification asks.
      joints[4 * s + k] = weights[4 * s + k] ? rig.skin_bones[4 * i + k] : 0;
    }
  }
  if (rig.bone_count() <= 256) {
    std::vector<uint8_t> j8(joints.begin(), joints.end());
    attributes["JOINTS_0"] = add_accessor(m, add_view(m, j8.data(), j8.size(), TINYGLTF_TARGET_ARRAY_BUFFER),
                                          TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_TYPE_VEC4, count);
  } else {
    attributes["JOINTS_0"] = add_accessor(m, add_view(m, joints.data(), 2 * joints.size(), TINYGLTF_TARGET_ARRAY_BUFFER),
                                          TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_VEC4, count);
  }
  attributes["WEIGHTS_0"] = add_accessor(m, add_view(m, weights.data(), 2 * weights.size(), TINYGLTF_TARGET_ARRAY_BUFFER),
                                         TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_VEC4, count, true);
}

int put_indices(tinygltf::Model& m, const uint32_t* idx, size_t n, size_t vertex_count) {
  if (vertex_count <= 65535) {
    std::vector<uint16_t> i16(idx, idx + n);
    return add_accessor(m, add_view(m, i16.data(), 2 * n, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER),
                        TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_SCALAR, n);
  }
  return add_accessor(m, add_view(m, idx, 4 * n, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER), TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT,
                      TINYGLTF_TYPE_SCALAR, n);
}

// Adds `mesh` and a node of it, named after it, to the skinned mesh nodes.
void add_mesh(tinygltf::Model& m, tinygltf::Mesh mesh, std::vector<tinygltf::Node>& mesh_nodes) {
  tinygltf::Node node;
  node.name = mesh.name;
  node.mesh = int(m.meshes.size());
  m.meshes.push_back(std::move(mesh));
  mesh_nodes.push_back(node);
}

// The rig's own mesh: positions, smooth normals, the skin; one primitive, one mesh node.
void bare_mesh(tinygltf::Model& m, const Rig& rig, std::vector<tinygltf::Node>& mesh_nodes) {
  const size_t V = rig.vertex_count();
  tinygltf::Primitive prim;
  prim.attributes["POSITION"] = put_floats(m, rig.rest_positions.data(), V, TINYGLTF_TYPE_VEC3, true);
  const std::vector<float> normals = vertex_normals(rig);
  prim.attributes["NORMAL"] = put_floats(m, normals.data(), V, TINYGLTF_TYPE_VEC3, false);
  put_skin(m, rig, SourceLink{}, 0, V, prim.attributes);
  prim.indices = put_indices(m, rig.triangles.data(), rig.triangles.size(), V);
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  tinygltf::Mesh mesh;
  // Names are bytes in a rig file; glTF's JSON needs UTF-8 (its writer throws on anything else).
  mesh.name = rig.source_name.empty() ? "ossify" : valid_utf8(rig.source_name);
  mesh.primitives.push_back(prim);
  add_mesh(m, std::move(mesh), mesh_nodes);
}

int add_image(tinygltf::Model& m, const LookImage& image) {
  tinygltf::Image out;
  out.name = valid_utf8(image.name);
  out.mimeType = image.mime_type;
  out.bufferView = add_view(m, image.bytes.data(), image.bytes.size(), 0);
  m.images.push_back(out);
  return int(m.images.size() - 1);
}

// An OBJ, FBX or Collada source: one mesh, one vertex buffer (the source's own: an OBJ's v/vt/vn
// corners, assimp's meshes back to back), one primitive per material; each material's colour and
// base colour texture as glTF PBR (metallic 0, rough 1).
void look_meshes(tinygltf::Model& m, const Rig& rig, const SourceLook& look, std::vector<tinygltf::Node>& mesh_nodes) {
  const size_t S = look.positions.size() / 3;
  std::map<std::string, int> attributes;
  attributes["POSITION"] = put_floats(m, look.positions.data(), S, TINYGLTF_TYPE_VEC3, true);
  if (!look.normals.empty()) attributes["NORMAL"] = put_floats(m, look.normals.data(), S, TINYGLTF_TYPE_VEC3, false);
  if (!look.uvs.empty()) attributes["TEXCOORD_0"] = put_floats(m, look.uvs.data(), S, TINYGLTF_TYPE_VEC2, false);
  put_skin(m, rig, look.link, 0, S, attributes);
  std::vector<int> image_of(look.images.size(), -1);
  for (const LookMaterial& lm : look.materials) {
    tinygltf::Material mat;
    mat.name = valid_utf8(lm.name);
    mat.pbrMetallicRoughness.baseColorFactor.assign(lm.base_color, lm.base_color + 4);
    mat.pbrMetallicRoughness.metallicFactor = 0.0;
    mat.pbrMetallicRoughness.roughnessFactor = 1.0;
    if (lm.base_color[3] < 1.0f) mat.alphaMode = "BLEND";
    if (lm.base_color_image >= 0) {
      int& image = image_of[size_t(lm.base_color_image)];
      if (image < 0) image = add_image(m, look.images[size_t(lm.base_color_image)]);
      tinygltf::Texture tex;
      tex.source = image;
      m.textures.push_back(tex);
      mat.pbrMetallicRoughness.baseColorTexture.index = int(m.textures.size() - 1);
    }
    m.materials.push_back(mat);
  }
  // Primitives in order of each material's first triangle.
  std::vector<uint32_t> order;
  std::map<uint32_t, std::vector<uint32_t>> groups;
  for (size_t t = 0; t < look.triangle_materials.size(); ++t) {
    const uint32_t mat = look.triangle_materials[t];
    if (!groups.count(mat)) order.push_back(mat);
    groups[mat].insert(groups[mat].end(), &look.triangles[3 * t], &look.triangles[3 * t + 3]);
  }
  tinygltf::Mesh mesh;
  mesh.name = valid_utf8(std::filesystem::path(look.path).stem().string());
  for (uint32_t mat : order) {
    tinygltf::Primitive prim;
    prim.attributes = attributes;
    prim.indices = put_indices(m, groups[mat].data(), groups[mat].size(), S);
    prim.material = mat == kNoMaterial ? -1 : int(mat);
    prim.mode = TINYGLTF_MODE_TRIANGLES;
    mesh.primitives.push_back(prim);
  }
  add_mesh(m, std::move(mesh), mesh_nodes);
}

bool is_skin_attribute(const std::string& name) {
  return name.rfind("JOINTS_", 0) == 0 || name.rfind("WEIGHTS_", 0) == 0;
}

// A glTF source, copied: its materials, textures, samplers and images (embedded), and for each
// linked primitive every attribute but the skin, in the source's vertex order, with the rig's
// skin in place of the source's and no morph targets. A primitive that is not skinned in the
// source is brought to world space, as the bake read it.
Status gltf_meshes(tinygltf::Model& m, const Rig& rig, const SourceLook& look, std::vector<tinygltf::Node>& mesh_nodes) {
  // The look holds the images' bytes already (read_source_look); the model is read for the rest.
  auto loaded = detail::load_gltf_model(look.path, nullptr);
  if (!loaded) return Error{loaded.message()};
  const tinygltf::Model& src = *loaded;
  if (look.images.size() != src.images.size()) return Error{look.path + ": changed while it was being read"};
  auto world = detail::gltf_rest_world(src, look.path);
  if (!world) return Error{world.message()};
  m.samplers = src.samplers;
  m.textures = src.textures;
  m.materials = src.materials;
  for (size_t n = 0; n < src.images.size(); ++n) {
    if (look.images[n].bytes.empty())
      return Error{look.path + ": image " + std::to_string(n) + " (" + src.images[n].uri + ") cannot be read"};
    LookImage image{src.images[n].name, look.images[n].mime_type, look.images[n].bytes};
    if (image.mime_type.empty()) image.mime_type = src.images[n].mimeType;
    add_image(m, image);
  }
  // Extensions of the look carry over; those of geometry this export re-encodes do not.
  for (const auto* list : {&src.extensionsUsed, &src.extensionsRequired})
    for (const std::string& e : *list) {
      if (e == "KHR_draco_mesh_compression" || e == "EXT_meshopt_compression" || e == "KHR_materials_variants") continue;
      auto& out = list == &src.extensionsUsed ? m.extensionsUsed : m.extensionsRequired;
      if (std::find(out.begin(), out.end(), e) == out.end()) out.push_back(e);
    }
  std::map<uint32_t, int> mesh_of_node;  // source node → output mesh
  size_t first = 0;
  for (const SourcePart& part : look.link.parts) {
    const tinygltf::Node& node = src.nodes[part.node];
    const tinygltf::Primitive& sp = src.meshes[part.mesh].primitives[part.primitive];
    const std::string what = look.path + ": mesh " + std::to_string(part.mesh) + " primitive " + std::to_string(part.primitive);
    auto [it, fresh] = mesh_of_node.emplace(part.node, int(m.meshes.size()));
    if (fresh) {
      tinygltf::Mesh mesh;
      mesh.name = valid_utf8(src.meshes[part.mesh].name);
      m.meshes.push_back(mesh);
      tinygltf::Node out;
      out.name = valid_utf8(node.name.empty() ? src.meshes[part.mesh].name : node.name);
      out.mesh = it->second;
      mesh_nodes.push_back(out);
    }
    const bool moved = node.skin < 0 && (*world)[part.node] != detail::identity4();
    const detail::Mat4& w = (*world)[part.node];
    tinygltf::Primitive prim;
    prim.mode = TINYGLTF_MODE_TRIANGLES;
    prim.material = sp.material;
    prim.attributes["POSITION"] = put_floats(m, &look.positions[3 * first], part.vertex_count, TINYGLTF_TYPE_VEC3, true);
    // Directions under the node's rest transform: normals by its inverse transpose, tangents by
    // the transform itself, each renormalised (a tangent's w, its handedness, is kept).
    detail::Mat4 inverse{}, normal_matrix = detail::identity4();
    if (detail::invert_affine(w, inverse))
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) normal_matrix[size_t(c * 4 + r)] = inverse[size_t(r * 4 + c)];
    auto turn = [](const detail::Mat4& t, double* d) {
      const double x = t[0] * d[0] + t[4] * d[1] + t[8] * d[2], y = t[1] * d[0] + t[5] * d[1] + t[9] * d[2],
                   z = t[2] * d[0] + t[6] * d[1] + t[10] * d[2];
      const double len = std::sqrt(x * x + y * y + z * z);
      if (len > 1e-30) d[0] = x / len, d[1] = y / len, d[2] = z / len;
    };
    for (const auto& [name, index] : sp.attributes) {
      if (name == "POSITION" || is_skin_attribute(name)) continue;
      auto values = detail::read_accessor(src, index, what + " " + name);
      if (!values) return Error{values.message()};
      const tinygltf::Accessor& like = src.accessors[size_t(index)];
      if (like.count != part.vertex_count) return Error{what + ": " + name + " has the wrong count"};
      const bool normal = name == "NORMAL" && like.type == TINYGLTF_TYPE_VEC3;
      const bool tangent = name == "TANGENT" && like.type == TINYGLTF_TYPE_VEC4;
      if (moved && (normal || tangent)) {
        const size_t stride = normal ? 3 : 4;
        for (size_t v = 0; v < part.vertex_count; ++v) turn(normal ? normal_matrix : w, &(*values)[stride * v]);
        tinygltf::Accessor as_float = like;
        as_float.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
        as_float.normalized = false;
        prim.attributes[name] = put_like(m, *values, as_float, part.vertex_count, TINYGLTF_TARGET_ARRAY_BUFFER);
        continue;
      }
      prim.attributes[name] = put_like(m, *values, like, part.vertex_count, TINYGLTF_TARGET_ARRAY_BUFFER);
    }
    put_skin(m, rig, look.link, first, part.vertex_count, prim.attributes);
    if (sp.indices >= 0) {
      auto idx = detail::read_accessor(src, sp.indices, what + " indices");
      if (!idx) return Error{idx.message()};
      std::vector<uint32_t> i32(idx->begin(), idx->end());
      prim.indices = put_indices(m, i32.data(), i32.size(), part.vertex_count);
    }
    m.meshes[size_t(it->second)].primitives.push_back(prim);
    first += part.vertex_count;
  }
  return {};
}

}  // namespace

Result<std::vector<uint8_t>> export_gltf(const Rig& rig, bool binary, const SourceLook* look) {
  if (Status st = validate_rig(rig); !st) return Error{st.message()};
  const size_t J = rig.bone_count(), F = rig.frame_count();
  tinygltf::Model m;
  m.asset.version = "2.0";
  m.asset.generator = "Ossify";
  m.buffers.resize(1);

  std::vector<tinygltf::Node> mesh_nodes;
  if (!look) {
    bare_mesh(m, rig, mesh_nodes);
  } else if (look->gltf) {
    if (Status st = gltf_meshes(m, rig, *look, mesh_nodes); !st) return Error{st.message()};
  } else {
    look_meshes(m, rig, *look, mesh_nodes);
  }

  // Nodes: first the skinned meshes (roots without transform, as the specification recommends),
  // then joint j at node J0 + j.
  tinygltf::Scene scene;
  for (tinygltf::Node& node : mesh_nodes) {
    node.skin = 0;
    scene.nodes.push_back(int(m.nodes.size()));
    m.nodes.push_back(node);
  }
  const int J0 = int(m.nodes.size());
  for (size_t j = 0; j < J; ++j) {
    tinygltf::Node n;
    n.name = rig.bone_names.empty() || rig.bone_names[j].empty() ? "bone_" + std::to_string(j) : valid_utf8(rig.bone_names[j]);
    const int p = rig.parents[j];
    for (int c = 0; c < 3; ++c)
      n.translation.push_back(double(rig.joints[3 * j + size_t(c)]) - (p >= 0 ? double(rig.joints[3 * size_t(p) + size_t(c)]) : 0.0));
    m.nodes.push_back(n);
    if (p >= 0)
      m.nodes[size_t(J0 + p)].children.push_back(int(J0 + int(j)));
    else
      scene.nodes.push_back(int(J0 + int(j)));
  }
  m.scenes.push_back(scene);
  m.defaultScene = 0;

  tinygltf::Skin skin;
  skin.name = "ossify_skin";
  std::vector<float> ibm(16 * J, 0.0f);
  for (size_t j = 0; j < J; ++j) {
    float* b = &ibm[16 * j];  // column-major translate(−q_j)
    b[0] = b[5] = b[10] = b[15] = 1.0f;
    for (int c = 0; c < 3; ++c) b[12 + c] = -rig.joints[3 * j + size_t(c)];
    skin.joints.push_back(J0 + int(j));
  }
  skin.inverseBindMatrices = add_accessor(m, add_view(m, ibm.data(), 4 * ibm.size(), 0), TINYGLTF_COMPONENT_TYPE_FLOAT,
                                          TINYGLTF_TYPE_MAT4, J);
  for (size_t j = 0; j < J; ++j)
    if (rig.parents[j] < 0) {
      skin.skeleton = J0 + int(j);
      break;
    }
  m.skins.push_back(skin);

  // One animation per clip: local tracks, one hemisphere per joint's rotation sequence, each clip
  // from time 0 at its own fps.
  std::vector<float> l_rot(4 * F * J), l_trans(3 * F * J);
  for (size_t k = 0; k < F; ++k)
    global_to_local<float>(rig.parents, rig.joints, std::span(&rig.rotations[4 * k * J], 4 * J),
                           std::span(&rig.translations[3 * k * J], 3 * J), std::span(&l_rot[4 * k * J], 4 * J),
                           std::span(&l_trans[3 * k * J], 3 * J));
  const std::vector<Clip> clips = rig.clip_list();
  for (size_t c = 0; c < clips.size(); ++c) {
    const size_t k0 = clips[c].first_frame, n = clips[c].frame_count;
    std::vector<float> times(n);
    for (size_t k = 0; k < n; ++k) times[k] = float(double(k) / double(clips[c].fps));
    const int time_acc = add_accessor(m, add_view(m, times.data(), 4 * n, 0), TINYGLTF_COMPONENT_TYPE_FLOAT,
                                      TINYGLTF_TYPE_SCALAR, n, false, {double(times.front())}, {double(times.back())});
    tinygltf::Animation anim;
    // The clip's name; a one-clip rig without a clip table keeps the name earlier exports used.
    anim.name = rig.clips.empty() ? "ossify" : clips[c].name.empty() ? "clip " + std::to_string(c) : valid_utf8(clips[c].name);
    for (size_t j = 0; j < J; ++j) {
      std::vector<float> r(4 * n), t(3 * n);
      for (size_t k = 0; k < n; ++k) {
        float* q = &r[4 * k];
        const float* src = &l_rot[4 * ((k0 + k) * J + j)];
        float norm = 0;
        for (int x = 0; x < 4; ++x) q[x] = src[x], norm += q[x] * q[x];
        norm = std::sqrt(norm);
        for (int x = 0; x < 4; ++x) q[x] /= norm;
        if (k > 0 && q[0] * q[-4] + q[1] * q[-3] + q[2] * q[-2] + q[3] * q[-1] < 0)
          for (int x = 0; x < 4; ++x) q[x] = -q[x];
        std::copy_n(&l_trans[3 * ((k0 + k) * J + j)], 3, &t[3 * k]);
      }
      const int ra = add_accessor(m, add_view(m, r.data(), 4 * r.size(), 0), TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC4, n);
      const int ta = add_accessor(m, add_view(m, t.data(), 4 * t.size(), 0), TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n);
      for (auto [acc, path] : {std::pair{ta, "translation"}, {ra, "rotation"}}) {
        tinygltf::AnimationSampler s;
        s.input = time_acc;
        s.output = acc;
        s.interpolation = "LINEAR";
        anim.samplers.push_back(s);
        tinygltf::AnimationChannel ch;
        ch.sampler = int(anim.samplers.size() - 1);
        ch.target_node = J0 + int(j);
        ch.target_path = path;
        anim.channels.push_back(ch);
      }
    }
    m.animations.push_back(anim);
  }
  m.buffers[0].data.resize((m.buffers[0].data.size() + 3) / 4 * 4, 0);

  std::ostringstream os;
  tinygltf::TinyGLTF writer;
  // tinygltf's JSON library reports some failures by throwing; none may cross this API.
  try {
    if (!writer.WriteGltfSceneToStream(&m, os, !binary, binary)) return Error{"tinygltf could not serialise the model"};
  } catch (const std::exception& e) {
    return Error{std::string("tinygltf could not serialise the model: ") + e.what()};
  }
  const std::string s = os.str();
  return std::vector<uint8_t>(s.begin(), s.end());
}

Status write_gltf(const std::string& path, const Rig& rig, const SourceLook* look) {
  std::string ext = path.size() >= 5 ? path.substr(path.size() - 5) : "";
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  const bool binary = ext.size() >= 4 && ext.substr(ext.size() - 4) == ".glb";
  if (!binary && ext != ".gltf") return Error{path + ": the glTF export needs a .glb or .gltf name"};
  auto bytes = export_gltf(rig, binary, look);
  if (!bytes) return Error{path + ": " + bytes.message()};
  return write_file_atomic(path, *bytes);
}

}  // namespace ossify
