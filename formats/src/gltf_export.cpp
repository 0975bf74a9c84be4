#include "ossify/formats/gltf_export.h"

#include <tiny_gltf.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <exception>
#include <sstream>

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

}  // namespace

Result<std::vector<uint8_t>> export_gltf(const Rig& rig, bool binary) {
  if (Status st = validate_rig(rig); !st) return Error{st.message()};
  const size_t V = rig.vertex_count(), T = rig.triangle_count(), J = rig.bone_count(), F = rig.frame_count();
  tinygltf::Model m;
  m.asset.version = "2.0";
  m.asset.generator = "Ossify";
  m.buffers.resize(1);

  // Mesh.
  std::vector<double> lo(3, 1e300), hi(3, -1e300);
  for (size_t i = 0; i < V; ++i)
    for (int c = 0; c < 3; ++c)
      lo[size_t(c)] = std::min(lo[size_t(c)], double(rig.rest_positions[3 * i + size_t(c)])),
      hi[size_t(c)] = std::max(hi[size_t(c)], double(rig.rest_positions[3 * i + size_t(c)]));
  const int pos = add_accessor(m, add_view(m, rig.rest_positions.data(), 12 * V, TINYGLTF_TARGET_ARRAY_BUFFER),
                               TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, V, false, lo, hi);
  const std::vector<float> normals = vertex_normals(rig);
  const int nrm = add_accessor(m, add_view(m, normals.data(), 12 * V, TINYGLTF_TARGET_ARRAY_BUFFER),
                               TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, V);
  std::vector<uint16_t> weights(4 * V);
  weights_to_unorm16(rig.skin_weights, weights);
  // Unused slots name joint 0 with weight 0, as the specification asks.
  std::vector<uint16_t> joints16(4 * V);
  for (size_t n = 0; n < 4 * V; ++n) joints16[n] = weights[n] ? rig.skin_bones[n] : 0;
  int jnt;
  if (J <= 256) {
    std::vector<uint8_t> joints8(joints16.begin(), joints16.end());
    jnt = add_accessor(m, add_view(m, joints8.data(), 4 * V, TINYGLTF_TARGET_ARRAY_BUFFER),
                       TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_TYPE_VEC4, V);
  } else {
    jnt = add_accessor(m, add_view(m, joints16.data(), 8 * V, TINYGLTF_TARGET_ARRAY_BUFFER),
                       TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_VEC4, V);
  }
  const int wgt = add_accessor(m, add_view(m, weights.data(), 8 * V, TINYGLTF_TARGET_ARRAY_BUFFER),
                               TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_VEC4, V, true);
  int idx;
  if (V <= 65535) {
    std::vector<uint16_t> i16(rig.triangles.begin(), rig.triangles.end());
    idx = add_accessor(m, add_view(m, i16.data(), 2 * i16.size(), TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER),
                       TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_SCALAR, 3 * T);
  } else {
    idx = add_accessor(m, add_view(m, rig.triangles.data(), 4 * rig.triangles.size(), TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER),
                       TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR, 3 * T);
  }
  tinygltf::Primitive prim;
  prim.attributes = {{"POSITION", pos}, {"NORMAL", nrm}, {"JOINTS_0", jnt}, {"WEIGHTS_0", wgt}};
  prim.indices = idx;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  tinygltf::Mesh mesh;
  // Names are bytes in a rig file; glTF's JSON needs UTF-8 (its writer throws on anything else).
  mesh.name = rig.source_name.empty() ? "ossify" : valid_utf8(rig.source_name);
  mesh.primitives.push_back(prim);
  m.meshes.push_back(mesh);

  // Nodes: 0 is the skinned mesh (a root without transform, as the specification recommends);
  // 1 + j is joint j.
  tinygltf::Node mesh_node;
  mesh_node.name = mesh.name;
  mesh_node.mesh = 0;
  mesh_node.skin = 0;
  m.nodes.push_back(mesh_node);
  tinygltf::Scene scene;
  scene.nodes.push_back(0);
  for (size_t j = 0; j < J; ++j) {
    tinygltf::Node n;
    n.name = rig.bone_names.empty() || rig.bone_names[j].empty() ? "bone_" + std::to_string(j) : valid_utf8(rig.bone_names[j]);
    const int p = rig.parents[j];
    for (int c = 0; c < 3; ++c)
      n.translation.push_back(double(rig.joints[3 * j + size_t(c)]) - (p >= 0 ? double(rig.joints[3 * size_t(p) + size_t(c)]) : 0.0));
    m.nodes.push_back(n);
    if (p >= 0)
      m.nodes[1 + size_t(p)].children.push_back(int(1 + j));
    else
      scene.nodes.push_back(int(1 + j));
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
    skin.joints.push_back(int(1 + j));
  }
  skin.inverseBindMatrices = add_accessor(m, add_view(m, ibm.data(), 4 * ibm.size(), 0), TINYGLTF_COMPONENT_TYPE_FLOAT,
                                          TINYGLTF_TYPE_MAT4, J);
  for (size_t j = 0; j < J; ++j)
    if (rig.parents[j] < 0) {
      skin.skeleton = int(1 + j);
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
        ch.target_node = int(1 + j);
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

Status write_gltf(const std::string& path, const Rig& rig) {
  std::string ext = path.size() >= 5 ? path.substr(path.size() - 5) : "";
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  const bool binary = ext.size() >= 4 && ext.substr(ext.size() - 4) == ".glb";
  if (!binary && ext != ".gltf") return Error{path + ": the glTF export needs a .glb or .gltf name"};
  auto bytes = export_gltf(rig, binary);
  if (!bytes) return Error{path + ": " + bytes.message()};
  return write_file_atomic(path, *bytes);
}

}  // namespace ossify
