#include "ossify/formats/gltf_bake.h"

#include <tiny_gltf.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <limits>

#include "gltf_access.h"
#include "gltf_math.h"

namespace ossify {

using detail::Mat4;
using detail::Quat;
using detail::Vec3;

namespace {

// Images are never needed to bake geometry: skip decoding them.
bool skip_image(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int, void*) {
  return true;
}

// Keeps each image's encoded bytes, undecoded, by image index.
bool keep_image(tinygltf::Image*, const int index, std::string*, std::string*, int, int, const unsigned char* bytes,
                int size, void* user) {
  auto& images = *static_cast<std::vector<std::vector<uint8_t>>*>(user);
  if (index < 0 || size < 0) return false;
  if (images.size() <= size_t(index)) images.resize(size_t(index) + 1);
  images[size_t(index)].assign(bytes, bytes + size);
  return true;
}

}  // namespace

namespace detail {

Result<tinygltf::Model> load_gltf_model(const std::string& path, std::vector<std::vector<uint8_t>>* images) {
  tinygltf::TinyGLTF loader;
  if (images) loader.SetImageLoader(keep_image, images);
  else loader.SetImageLoader(skip_image, nullptr);
  tinygltf::Model model;
  std::string err, warn;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return Error{path + ": no such file"};
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  bool ok = ext == ".glb" ? loader.LoadBinaryFromFile(&model, &err, &warn, path)
                          : loader.LoadASCIIFromFile(&model, &err, &warn, path);
  if (!ok) {
    while (!err.empty() && (err.back() == '\n' || err.back() == '\r')) err.pop_back();
    std::replace(err.begin(), err.end(), '\n', ' ');
    return Error{path + ": invalid glTF: " + (err.empty() ? std::string("unreadable") : err)};
  }
  if (images) images->resize(model.images.size());
  return model;
}

}  // namespace detail

namespace {

Result<tinygltf::Model> load_model(const std::string& path) { return detail::load_gltf_model(path, nullptr); }

int component_count(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR: return 1;
    case TINYGLTF_TYPE_VEC2: return 2;
    case TINYGLTF_TYPE_VEC3: return 3;
    case TINYGLTF_TYPE_VEC4: return 4;
    case TINYGLTF_TYPE_MAT4: return 16;
    default: return 0;
  }
}

double read_component(const unsigned char* p, int type, bool normalized) {
  switch (type) {
    case TINYGLTF_COMPONENT_TYPE_FLOAT: { float f; std::memcpy(&f, p, 4); return f; }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return normalized ? p[0] / 255.0 : p[0];
    case TINYGLTF_COMPONENT_TYPE_BYTE: { double v = int8_t(p[0]); return normalized ? std::max(v / 127.0, -1.0) : v; }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: { uint16_t v; std::memcpy(&v, p, 2); return normalized ? v / 65535.0 : v; }
    case TINYGLTF_COMPONENT_TYPE_SHORT: { int16_t v; std::memcpy(&v, p, 2); return normalized ? std::max(v / 32767.0, -1.0) : v; }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: { uint32_t v; std::memcpy(&v, p, 4); return v; }
    default: return std::numeric_limits<double>::quiet_NaN();
  }
}

// Reads a buffer-view region of `count` elements of `comps` components each, bounds-checked.
Status read_view(const tinygltf::Model& m, int view_index, size_t byte_offset, size_t count, int comps,
                 int ctype, bool normalized, std::vector<double>& out, size_t out_offset, const std::string& what) {
  if (view_index < 0 || size_t(view_index) >= m.bufferViews.size()) return Error{what + ": bad bufferView index"};
  const auto& view = m.bufferViews[size_t(view_index)];
  if (view.buffer < 0 || size_t(view.buffer) >= m.buffers.size()) return Error{what + ": bad buffer index"};
  const auto& buf = m.buffers[size_t(view.buffer)].data;
  size_t csize = size_t(tinygltf::GetComponentSizeInBytes(uint32_t(ctype)));
  if (csize == size_t(-1) || csize == 0) return Error{what + ": unsupported component type " + std::to_string(ctype)};
  size_t elem = csize * size_t(comps);
  size_t stride = view.byteStride ? view.byteStride : elem;
  size_t begin = view.byteOffset + byte_offset;
  if (count > 0) {
    size_t need = begin + stride * (count - 1) + elem;
    if (need > view.byteOffset + view.byteLength || need > buf.size())
      return Error{what + ": accessor runs past the end of its buffer"};
  }
  for (size_t n = 0; n < count; ++n)
    for (int c = 0; c < comps; ++c)
      out[out_offset + n * size_t(comps) + size_t(c)] = read_component(&buf[begin + n * stride + size_t(c) * csize], ctype, normalized);
  return {};
}

// All elements of an accessor as doubles (count x components), sparse substitution applied.

}  // namespace

namespace detail {

Result<std::vector<double>> read_accessor(const tinygltf::Model& m, int index, const std::string& what, int* comps_out) {
  if (index < 0 || size_t(index) >= m.accessors.size()) return Error{what + ": bad accessor index " + std::to_string(index)};
  const auto& acc = m.accessors[size_t(index)];
  int comps = component_count(acc.type);
  if (comps == 0) return Error{what + ": unsupported accessor type"};
  std::vector<double> out(acc.count * size_t(comps), 0.0);
  if (acc.bufferView >= 0) {
    Status s = read_view(m, acc.bufferView, acc.byteOffset, acc.count, comps, acc.componentType, acc.normalized, out, 0, what);
    if (!s) return Error{s.message()};
  }
  if (acc.sparse.isSparse) {
    size_t n = size_t(acc.sparse.count);
    std::vector<double> idx(n), val(n * size_t(comps));
    Status s = read_view(m, acc.sparse.indices.bufferView, size_t(acc.sparse.indices.byteOffset), n, 1,
                         acc.sparse.indices.componentType, false, idx, 0, what + " (sparse indices)");
    if (!s) return Error{s.message()};
    s = read_view(m, acc.sparse.values.bufferView, size_t(acc.sparse.values.byteOffset), n, comps, acc.componentType,
                  acc.normalized, val, 0, what + " (sparse values)");
    if (!s) return Error{s.message()};
    for (size_t e = 0; e < n; ++e) {
      if (!(idx[e] >= 0 && idx[e] < double(acc.count))) return Error{what + ": sparse index out of range"};
      std::copy_n(&val[e * size_t(comps)], comps, &out[size_t(idx[e]) * size_t(comps)]);
    }
  }
  for (double v : out)
    if (!std::isfinite(v)) return Error{what + ": contains NaN or Inf"};
  if (comps_out) *comps_out = comps;
  return out;
}

}  // namespace detail

namespace {

using detail::read_accessor;

struct Channel {
  int node = -1;
  enum Path { kTranslation, kRotation, kScale, kWeights } path = kTranslation;
  enum Interp { kLinear, kStep, kCubic } interp = kLinear;
  std::vector<double> times;
  std::vector<double> values;  // keys x width (x 3 for cubic: in-tangent, value, out-tangent)
  int width = 0;
};

// The channel's value at time t, written to out[0..width).
void sample_channel(const Channel& ch, double t, double* out) {
  const size_t keys = ch.times.size();
  const int w = ch.width;
  const int stride = ch.interp == Channel::kCubic ? 3 * w : w;
  const int voff = ch.interp == Channel::kCubic ? w : 0;  // the value element inside a cubic key
  auto value = [&](size_t k) { return &ch.values[k * size_t(stride) + size_t(voff)]; };
  if (keys == 1 || t <= ch.times.front()) { std::copy_n(value(0), w, out); return; }
  if (t >= ch.times.back()) { std::copy_n(value(keys - 1), w, out); return; }
  size_t i = size_t(std::upper_bound(ch.times.begin(), ch.times.end(), t) - ch.times.begin()) - 1;
  double t0 = ch.times[i], t1 = ch.times[i + 1], dt = t1 - t0;
  double u = dt > 0 ? (t - t0) / dt : 0.0;
  if (ch.interp == Channel::kStep) {
    std::copy_n(value(i), w, out);
  } else if (ch.interp == Channel::kLinear) {
    if (ch.path == Channel::kRotation) {
      Quat a, b;
      std::copy_n(value(i), 4, a.begin());
      std::copy_n(value(i + 1), 4, b.begin());
      Quat r = detail::slerp(a, b, u);
      std::copy_n(r.begin(), 4, out);
    } else {
      for (int c = 0; c < w; ++c) out[c] = (1 - u) * value(i)[c] + u * value(i + 1)[c];
    }
  } else {
    const double* v0 = value(i);
    const double* b0 = &ch.values[i * size_t(stride) + 2 * size_t(w)];        // out-tangent of key i
    const double* v1 = value(i + 1);
    const double* a1 = &ch.values[(i + 1) * size_t(stride)];                   // in-tangent of key i+1
    double u2 = u * u, u3 = u2 * u;
    double h00 = 2 * u3 - 3 * u2 + 1, h10 = u3 - 2 * u2 + u, h01 = -2 * u3 + 3 * u2, h11 = u3 - u2;
    for (int c = 0; c < w; ++c) out[c] = h00 * v0[c] + h10 * dt * b0[c] + h01 * v1[c] + h11 * dt * a1[c];
    if (ch.path == Channel::kRotation) {
      double n = std::sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2] + out[3] * out[3]);
      if (n > 0) for (int c = 0; c < 4; ++c) out[c] /= n;
    }
  }
}

struct NodePose {
  Vec3 t{0, 0, 0};
  Quat r{0, 0, 0, 1};
  Vec3 s{1, 1, 1};
  bool has_matrix = false;
  Mat4 matrix = detail::identity4();
  std::vector<double> weights;
  Mat4 local() const { return has_matrix ? matrix : detail::compose_trs(t, r, s); }
};

// One triangle primitive, appended to the baked mesh at `first_vertex`.
struct Part {
  int node = -1, skin = -1, mesh = -1, primitive = -1;
  size_t first_vertex = 0, vertex_count = 0;
  std::vector<double> positions;                 // n x 3
  std::vector<std::vector<double>> targets;      // per morph target, n x 3 position deltas
  std::vector<double> joints, weights;           // n x 4 when skinned
};

Result<int> pick_clip(const tinygltf::Model& m, const std::string& clip, const std::string& path) {
  if (m.animations.empty()) return Error{path + ": has no animation to bake"};
  if (clip.empty()) return 0;
  for (size_t a = 0; a < m.animations.size(); ++a)
    if (m.animations[a].name == clip) return int(a);
  int index = -1;
  auto [p, ec] = std::from_chars(clip.data(), clip.data() + clip.size(), index);
  if (ec == std::errc() && p == clip.data() + clip.size() && index >= 0 && size_t(index) < m.animations.size()) return index;
  std::string names;
  for (size_t a = 0; a < m.animations.size(); ++a)
    names += (a ? ", " : "") + std::to_string(a) + "=" + (m.animations[a].name.empty() ? "(unnamed)" : m.animations[a].name);
  return Error{path + ": no animation '" + clip + "' (clips: " + names + ")"};
}

}  // namespace

Result<std::vector<std::string>> list_gltf_clips(const std::string& path) {
  auto model = load_model(path);
  if (!model) return model.error();
  std::vector<std::string> names;
  for (const auto& a : model->animations) names.push_back(a.name);
  return names;
}

Result<MeshAnimation> bake_gltf(const std::string& path, const GltfBakeOptions& options) {
  if (!(options.fps > 0 && options.fps <= 10000)) return Error{path + ": --fps must be in (0, 10000]"};
  auto loaded = load_model(path);
  if (!loaded) return loaded.error();
  const tinygltf::Model& m = *loaded;
  auto clip_index = pick_clip(m, options.clip, path);
  if (!clip_index) return clip_index.error();

  const size_t node_count = m.nodes.size();
  std::vector<int> parent(node_count, -1);
  for (size_t n = 0; n < node_count; ++n)
    for (int c : m.nodes[n].children) {
      if (c < 0 || size_t(c) >= node_count || parent[size_t(c)] != -1 || size_t(c) == n)
        return Error{path + ": node hierarchy is not a tree (node " + std::to_string(c) + ")"};
      parent[size_t(c)] = int(n);
    }
  // Depth-first order from the scene roots, so parents come before children.
  std::vector<int> roots;
  int scene = m.defaultScene >= 0 ? m.defaultScene : 0;
  if (size_t(scene) < m.scenes.size()) roots = m.scenes[size_t(scene)].nodes;
  else for (size_t n = 0; n < node_count; ++n) if (parent[n] < 0) roots.push_back(int(n));
  std::vector<int> order;
  std::vector<int> stack(roots.rbegin(), roots.rend());
  std::vector<char> seen(node_count, 0);
  while (!stack.empty()) {
    int n = stack.back();
    stack.pop_back();
    if (n < 0 || size_t(n) >= node_count || seen[size_t(n)]) return Error{path + ": node hierarchy has a cycle or a bad index"};
    seen[size_t(n)] = 1;
    order.push_back(n);
    const auto& ch = m.nodes[size_t(n)].children;
    for (auto it = ch.rbegin(); it != ch.rend(); ++it) stack.push_back(*it);
  }

  std::vector<NodePose> rest_pose(node_count);
  for (size_t n = 0; n < node_count; ++n) {
    const auto& node = m.nodes[n];
    NodePose& p = rest_pose[n];
    if (node.matrix.size() == 16) {
      p.has_matrix = true;
      std::copy_n(node.matrix.begin(), 16, p.matrix.begin());
    }
    if (node.translation.size() == 3) std::copy_n(node.translation.begin(), 3, p.t.begin());
    if (node.rotation.size() == 4) std::copy_n(node.rotation.begin(), 4, p.r.begin());
    if (node.scale.size() == 3) std::copy_n(node.scale.begin(), 3, p.s.begin());
    if (node.mesh >= 0 && size_t(node.mesh) < m.meshes.size()) p.weights = m.meshes[size_t(node.mesh)].weights;
    if (!node.weights.empty()) p.weights = node.weights;
  }

  // Gather the triangle primitives of every mesh node.
  MeshAnimation anim;
  std::vector<Part> parts;
  size_t total_vertices = 0;
  for (int n : order) {
    const auto& node = m.nodes[size_t(n)];
    if (node.mesh < 0) continue;
    if (size_t(node.mesh) >= m.meshes.size()) return Error{path + ": node " + std::to_string(n) + " has a bad mesh index"};
    const auto& mesh = m.meshes[size_t(node.mesh)];
    for (size_t pi = 0; pi < mesh.primitives.size(); ++pi) {
      const auto& prim = mesh.primitives[pi];
      if (prim.mode != TINYGLTF_MODE_TRIANGLES && prim.mode != -1) continue;
      std::string what = path + ": mesh '" + mesh.name + "' primitive " + std::to_string(pi);
      auto pos_it = prim.attributes.find("POSITION");
      if (pos_it == prim.attributes.end()) return Error{what + ": has no POSITION"};
      int comps = 0;
      auto pos = read_accessor(m, pos_it->second, what + " POSITION", &comps);
      if (!pos) return pos.error();
      if (comps != 3) return Error{what + ": POSITION is not VEC3"};
      Part part;
      part.node = n;
      part.mesh = node.mesh;
      part.primitive = int(pi);
      part.first_vertex = total_vertices;
      part.vertex_count = pos->size() / 3;
      part.positions = std::move(*pos);
      for (size_t ti = 0; ti < prim.targets.size(); ++ti) {
        auto t = prim.targets[ti].find("POSITION");
        if (t == prim.targets[ti].end()) { part.targets.emplace_back(part.positions.size(), 0.0); continue; }
        auto d = read_accessor(m, t->second, what + " morph target " + std::to_string(ti));
        if (!d) return d.error();
        if (d->size() != part.positions.size()) return Error{what + ": morph target " + std::to_string(ti) + " has the wrong count"};
        part.targets.push_back(std::move(*d));
      }
      if (node.skin >= 0) {
        if (size_t(node.skin) >= m.skins.size()) return Error{what + ": bad skin index"};
        part.skin = node.skin;
        auto j = prim.attributes.find("JOINTS_0");
        auto w = prim.attributes.find("WEIGHTS_0");
        if (j == prim.attributes.end() || w == prim.attributes.end()) return Error{what + ": skinned but has no JOINTS_0/WEIGHTS_0"};
        auto jv = read_accessor(m, j->second, what + " JOINTS_0");
        if (!jv) return jv.error();
        auto wv = read_accessor(m, w->second, what + " WEIGHTS_0");
        if (!wv) return wv.error();
        if (jv->size() != part.vertex_count * 4 || wv->size() != part.vertex_count * 4)
          return Error{what + ": JOINTS_0/WEIGHTS_0 must be VEC4 with one element per vertex"};
        size_t joint_count = m.skins[size_t(node.skin)].joints.size();
        for (double ji : *jv)
          if (ji < 0 || ji >= double(joint_count)) return Error{what + ": JOINTS_0 refers to joint " + std::to_string(ji) + " of " + std::to_string(joint_count)};
        part.joints = std::move(*jv);
        part.weights = std::move(*wv);
      }
      // Indices, offset into the combined mesh.
      std::vector<double> idx;
      if (prim.indices >= 0) {
        auto iv = read_accessor(m, prim.indices, what + " indices");
        if (!iv) return iv.error();
        idx = std::move(*iv);
      } else {
        idx.resize(part.vertex_count);
        for (size_t v = 0; v < idx.size(); ++v) idx[v] = double(v);
      }
      if (idx.size() % 3 != 0) return Error{what + ": index count is not a multiple of 3"};
      for (double v : idx) {
        if (v < 0 || v >= double(part.vertex_count)) return Error{what + ": index " + std::to_string(v) + " is out of range"};
        anim.triangles.push_back(uint32_t(part.first_vertex + size_t(v)));
      }
      total_vertices += part.vertex_count;
      parts.push_back(std::move(part));
    }
  }
  if (parts.empty() || anim.triangles.empty()) return Error{path + ": the scene has no triangle mesh"};

  // Animation channels of the chosen clip.
  const auto& clip = m.animations[size_t(*clip_index)];
  std::vector<Channel> channels;
  double t_begin = std::numeric_limits<double>::infinity(), t_end = -t_begin;
  for (const auto& c : clip.channels) {
    if (c.target_node < 0 || size_t(c.target_node) >= node_count) continue;
    if (c.sampler < 0 || size_t(c.sampler) >= clip.samplers.size()) return Error{path + ": animation channel has a bad sampler"};
    const auto& s = clip.samplers[size_t(c.sampler)];
    Channel ch;
    ch.node = c.target_node;
    if (c.target_path == "translation") ch.path = Channel::kTranslation, ch.width = 3;
    else if (c.target_path == "rotation") ch.path = Channel::kRotation, ch.width = 4;
    else if (c.target_path == "scale") ch.path = Channel::kScale, ch.width = 3;
    else if (c.target_path == "weights") ch.path = Channel::kWeights;
    else continue;
    if (s.interpolation == "STEP") ch.interp = Channel::kStep;
    else if (s.interpolation == "CUBICSPLINE") ch.interp = Channel::kCubic;
    else ch.interp = Channel::kLinear;
    auto times = read_accessor(m, s.input, path + ": animation input");
    if (!times) return times.error();
    auto values = read_accessor(m, s.output, path + ": animation output");
    if (!values) return values.error();
    ch.times = std::move(*times);
    ch.values = std::move(*values);
    if (ch.times.empty()) continue;
    for (size_t k = 1; k < ch.times.size(); ++k)
      if (ch.times[k] < ch.times[k - 1]) return Error{path + ": animation key times are not increasing"};
    size_t per_key = ch.interp == Channel::kCubic ? 3 : 1;
    if (ch.path == Channel::kWeights) {
      if (ch.values.size() % (ch.times.size() * per_key) != 0) return Error{path + ": morph weight output has the wrong count"};
      ch.width = int(ch.values.size() / (ch.times.size() * per_key));
    } else if (ch.values.size() != ch.times.size() * per_key * size_t(ch.width)) {
      return Error{path + ": animation output has the wrong count for its '" + c.target_path + "' channel"};
    }
    t_begin = std::min(t_begin, ch.times.front());
    t_end = std::max(t_end, ch.times.back());
    channels.push_back(std::move(ch));
  }
  if (channels.empty()) return Error{path + ": animation '" + clip.name + "' has no channels to bake"};

  // Skins: joint node indices and inverse bind matrices.
  struct Skin { std::vector<int> joints; std::vector<Mat4> ibm; };
  std::vector<Skin> skins(m.skins.size());
  for (size_t s = 0; s < m.skins.size(); ++s) {
    skins[s].joints = m.skins[s].joints;
    for (int j : skins[s].joints)
      if (j < 0 || size_t(j) >= node_count) return Error{path + ": skin " + std::to_string(s) + " has a bad joint index"};
    skins[s].ibm.assign(skins[s].joints.size(), detail::identity4());
    if (m.skins[s].inverseBindMatrices >= 0) {
      auto ibm = read_accessor(m, m.skins[s].inverseBindMatrices, path + ": inverseBindMatrices");
      if (!ibm) return ibm.error();
      if (ibm->size() != 16 * skins[s].joints.size()) return Error{path + ": inverseBindMatrices count differs from the joint count"};
      for (size_t j = 0; j < skins[s].joints.size(); ++j) std::copy_n(&(*ibm)[16 * j], 16, skins[s].ibm[j].begin());
    }
  }

  auto world_matrices = [&](const std::vector<NodePose>& pose) {
    std::vector<Mat4> world(node_count, detail::identity4());
    for (int n : order) {
      Mat4 local = pose[size_t(n)].local();
      world[size_t(n)] = parent[size_t(n)] >= 0 ? detail::mul(world[size_t(parent[size_t(n)])], local) : local;
    }
    return world;
  };

  // Evaluates every vertex for one pose; `animated` false gives the rest (bind) pose. Returns the
  // first vertex whose position is not a finite float (finite inputs can still overflow: a joint
  // scaled by 1e300, say), or SIZE_MAX.
  auto evaluate = [&](const std::vector<NodePose>& pose, bool animated, float* out) -> size_t {
    size_t first_bad = SIZE_MAX;
    std::vector<Mat4> world = world_matrices(pose);
    std::vector<std::vector<Mat4>> joint_mats(skins.size());
    for (size_t s = 0; s < skins.size(); ++s)
      for (size_t j = 0; j < skins[s].joints.size(); ++j)
        joint_mats[s].push_back(detail::mul(world[size_t(skins[s].joints[j])], skins[s].ibm[j]));
    for (const Part& part : parts) {
      const std::vector<double>& mw = pose[size_t(part.node)].weights;
      for (size_t v = 0; v < part.vertex_count; ++v) {
        double p[3] = {part.positions[3 * v], part.positions[3 * v + 1], part.positions[3 * v + 2]};
        if (animated)
          for (size_t t = 0; t < part.targets.size() && t < mw.size(); ++t)
            for (int c = 0; c < 3; ++c) p[c] += mw[t] * part.targets[t][3 * v + size_t(c)];
        Vec3 r{0, 0, 0};
        if (part.skin >= 0 && animated) {
          for (int s = 0; s < 4; ++s) {
            double w = part.weights[4 * v + size_t(s)];
            if (w == 0) continue;
            Vec3 q = detail::transform_point(joint_mats[size_t(part.skin)][size_t(part.joints[4 * v + size_t(s)])], p);
            for (int c = 0; c < 3; ++c) r[size_t(c)] += w * q[size_t(c)];
          }
        } else if (part.skin >= 0) {
          r = {p[0], p[1], p[2]};  // bind pose: joint matrices are identity by construction
        } else {
          r = detail::transform_point(world[size_t(part.node)], p);
        }
        for (int c = 0; c < 3; ++c) {
          const float x = float(r[size_t(c)]);
          out[3 * (part.first_vertex + v) + size_t(c)] = x;
          if (!std::isfinite(x)) first_bad = std::min(first_bad, part.first_vertex + v);
        }
      }
    }
    return first_bad;
  };
  auto not_finite = [&](size_t vertex, const std::string& pose) {
    return Error{path + ": vertex " + std::to_string(vertex) + " is NaN or Inf in " + pose +
                 " (its transforms overflow a float)"};
  };

  const double duration = t_end - t_begin;
  // Key times are float32: a clip of N frames at this fps may end a few ulps short of (N-1)/fps.
  // Checked as a double: a clip of 1e33 s would overflow the conversion to a count.
  const double frames = std::floor(duration * options.fps + 1e-3) + 1;
  if (!(frames <= 1000000)) return Error{path + ": clip is too long to bake at this fps"};
  const size_t frame_count = frames >= 1 ? size_t(frames) : 1;
  anim.rest.resize(total_vertices * 3);
  anim.frames.resize(frame_count * total_vertices * 3);
  if (size_t bad = evaluate(rest_pose, false, anim.rest.data()); bad != SIZE_MAX) return not_finite(bad, "the rest pose");
  std::vector<NodePose> pose;
  for (size_t k = 0; k < frame_count; ++k) {
    double t = std::min(t_end, t_begin + double(k) / options.fps);
    pose = rest_pose;
    for (const Channel& ch : channels) {
      NodePose& p = pose[size_t(ch.node)];
      double v[64];
      std::vector<double> wide;
      double* out = v;
      if (ch.width > 64) { wide.resize(size_t(ch.width)); out = wide.data(); }
      sample_channel(ch, t, out);
      switch (ch.path) {
        case Channel::kTranslation: std::copy_n(out, 3, p.t.begin()); p.has_matrix = false; break;
        case Channel::kRotation: std::copy_n(out, 4, p.r.begin()); p.has_matrix = false; break;
        case Channel::kScale: std::copy_n(out, 3, p.s.begin()); p.has_matrix = false; break;
        case Channel::kWeights: p.weights.assign(out, out + ch.width); break;
      }
    }
    if (size_t bad = evaluate(pose, true, anim.frames.data() + k * total_vertices * 3); bad != SIZE_MAX) {
      char when[64];
      std::snprintf(when, sizeof when, "frame %zu (t = %g s)", k, t);
      return not_finite(bad, when);
    }
  }
  anim.fps = options.fps;
  anim.rest_is_separate = true;
  // The source's vertex buffers, one per primitive, in the order their vertices were appended.
  anim.source.path = path;
  for (const Part& p : parts)
    anim.source.parts.push_back({uint32_t(p.node), uint32_t(p.mesh), uint32_t(p.primitive), uint32_t(p.vertex_count)});
  anim.name = std::filesystem::path(path).stem().string();
  if (!clip.name.empty()) anim.name += ":" + clip.name;

  // The authored skeleton, for measuring extracted ones.
  const Part* skinned = nullptr;
  for (const Part& p : parts) if (p.skin >= 0) { skinned = &p; break; }
  if (skinned) {
    const Skin& skin = skins[size_t(skinned->skin)];
    ReferenceSkeleton& ref = anim.reference;
    const size_t J = skin.joints.size();
    for (size_t j = 0; j < J; ++j) {
      const auto& node = m.nodes[size_t(skin.joints[j])];
      ref.joint_names.push_back(node.name.empty() ? "joint_" + std::to_string(j) : node.name);
      int a = parent[size_t(skin.joints[j])];
      int pj = -1;
      while (a >= 0 && pj < 0) {
        auto it = std::find(skin.joints.begin(), skin.joints.end(), a);
        if (it != skin.joints.end()) pj = int(it - skin.joints.begin());
        a = parent[size_t(a)];
      }
      ref.parents.push_back(pj);
      Mat4 bind;
      if (!detail::invert_affine(skin.ibm[j], bind)) bind = detail::identity4();
      for (int c = 0; c < 3; ++c) ref.joint_positions.push_back(float(bind[12 + size_t(c)]));
    }
    ref.vertex_joints.assign(total_vertices * 4, 0);
    ref.vertex_weights.assign(total_vertices * 4, 0.0f);
    for (const Part& p : parts) {
      if (p.skin != skinned->skin) continue;
      for (size_t v = 0; v < p.vertex_count; ++v) {
        double sum = 0;
        for (int s = 0; s < 4; ++s) sum += p.weights[4 * v + size_t(s)];
        for (int s = 0; s < 4; ++s) {
          size_t o = 4 * (p.first_vertex + v) + size_t(s);
          ref.vertex_joints[o] = uint16_t(p.joints[4 * v + size_t(s)]);
          ref.vertex_weights[o] = sum > 0 ? float(p.weights[4 * v + size_t(s)] / sum) : 0.0f;
        }
      }
    }
  }
  return anim;
}

}  // namespace ossify
