#include "ossify/formats/source_look.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <map>
#include <unordered_map>

#include "gltf_access.h"
#include "ossify/formats/assimp_bake.h"
#include "gltf_math.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/load_animation.h"
#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/obj_mesh.h"
#include "path_kind.h"

namespace fs = std::filesystem;

namespace ossify {

using detail::lower_extension;
namespace {

bool is_gltf(const std::string& path) { return detail::is_gltf_path(path); }

// The MIME type of encoded image bytes, from their signature: glTF's core takes PNG and JPEG.
std::string sniff_image(const std::vector<uint8_t>& b) {
  if (b.size() >= 8 && b[0] == 0x89 && b[1] == 'P' && b[2] == 'N' && b[3] == 'G') return "image/png";
  if (b.size() >= 3 && b[0] == 0xff && b[1] == 0xd8 && b[2] == 0xff) return "image/jpeg";
  return "";
}

void normalize3(float* n) {
  const double len = std::sqrt(double(n[0]) * n[0] + double(n[1]) * n[1] + double(n[2]) * n[2]);
  if (len > 1e-30) {
    for (int c = 0; c < 3; ++c) n[c] = float(n[c] / len);
  } else {
    n[0] = 0, n[1] = 1, n[2] = 0;
  }
}

// Area-weighted normals of `positions` (P x 3) over `triangles`, unit (+y where undefined).
std::vector<float> smooth_normals(const std::vector<float>& positions, const std::vector<uint32_t>& triangles) {
  std::vector<double> acc(positions.size(), 0.0);
  for (size_t t = 0; t + 2 < triangles.size(); t += 3) {
    const float* a = &positions[3 * size_t(triangles[t])];
    const float* b = &positions[3 * size_t(triangles[t + 1])];
    const float* c = &positions[3 * size_t(triangles[t + 2])];
    double e1[3], e2[3];
    for (int k = 0; k < 3; ++k) e1[k] = double(b[k]) - a[k], e2[k] = double(c[k]) - a[k];
    const double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
    for (int corner = 0; corner < 3; ++corner)
      for (int k = 0; k < 3; ++k) acc[3 * size_t(triangles[t + size_t(corner)]) + size_t(k)] += n[k];
  }
  std::vector<float> out(positions.size());
  for (size_t n = 0; n < acc.size(); ++n) out[n] = float(acc[n]);
  for (size_t i = 0; i + 2 < out.size(); i += 3) normalize3(&out[i]);
  return out;
}

// One .mtl file's materials, by name: Kd, d (or Tr) and map_Kd. The texture's path is taken
// relative to the .mtl's folder.
struct MtlEntry {
  float kd[3] = {1, 1, 1};
  float d = 1;
  std::string map_kd;
};

Status read_mtl(const std::string& path, std::map<std::string, MtlEntry>& out) {
  auto text = read_file(path);
  if (!text) return Error{text.message()};
  std::string current;
  size_t line_no = 0;
  size_t p = 0;
  while (p < text->size()) {
    size_t eol = text->find('\n', p);
    if (eol == std::string::npos) eol = text->size();
    std::string line = text->substr(p, eol - p);
    p = eol + 1;
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::vector<std::string> tok;
    for (size_t q = 0; q < line.size();) {
      while (q < line.size() && (line[q] == ' ' || line[q] == '\t')) ++q;
      size_t e = q;
      while (e < line.size() && line[e] != ' ' && line[e] != '\t') ++e;
      if (e > q) tok.push_back(line.substr(q, e - q));
      q = e;
    }
    if (tok.empty() || tok[0][0] == '#') continue;
    auto number = [&](size_t k, float& v) -> Status {
      char* end = nullptr;
      if (k >= tok.size()) return Error{path + ":" + std::to_string(line_no) + ": " + tok[0] + " has too few values"};
      v = std::strtof(tok[k].c_str(), &end);
      if (end == tok[k].c_str() || *end || !std::isfinite(v))
        return Error{path + ":" + std::to_string(line_no) + ": malformed number '" + tok[k] + "'"};
      return {};
    };
    if (tok[0] == "newmtl") {
      current = line.substr(line.find("newmtl") + 6);
      current.erase(0, current.find_first_not_of(" \t"));
      out[current] = {};
    } else if (current.empty()) {
      continue;
    } else if (tok[0] == "Kd") {
      for (int c = 0; c < 3; ++c)
        if (Status st = number(size_t(c) + 1, out[current].kd[c]); !st) return st;
    } else if (tok[0] == "d") {
      if (Status st = number(1, out[current].d); !st) return st;
    } else if (tok[0] == "Tr") {
      float tr = 0;
      if (Status st = number(1, tr); !st) return st;
      out[current].d = 1 - tr;
    } else if (tok[0] == "map_Kd" && tok.size() >= 2) {
      // Options (-bm 1, -s 1 1 1, ...) come first; the file name is the last token.
      out[current].map_kd = (fs::path(path).parent_path() / tok.back()).string();
    }
  }
  return {};
}

int add_image(SourceLook& look, const std::string& file, std::map<std::string, int>& by_path) {
  auto it = by_path.find(file);
  if (it != by_path.end()) return it->second;
  LookImage image;
  image.name = fs::path(file).filename().string();
  auto bytes = read_file(file);
  if (!bytes) return -1;
  image.bytes.assign(bytes->begin(), bytes->end());
  image.mime_type = sniff_image(image.bytes);
  look.images.push_back(std::move(image));
  by_path[file] = int(look.images.size() - 1);
  return int(look.images.size() - 1);
}

Status read_obj_look(const std::string& source, SourceLook& look) {
  auto mesh = read_obj(source, true);
  if (!mesh) return Error{mesh.message()};
  const ObjVertexBuffer b = obj_vertex_buffer(*mesh);
  const size_t S = b.position.size();
  if (!look.link.vertices.empty() && look.link.vertices.size() != S)
    return Error{source + ": its vertex buffer has " + std::to_string(S) + " vertices, where the rig's link names " +
                 std::to_string(look.link.vertices.size())};
  look.positions.resize(3 * S);
  for (size_t s = 0; s < S; ++s) std::copy_n(&mesh->positions[3 * size_t(b.position[s])], 3, &look.positions[3 * s]);
  look.triangles = b.corners;
  const bool any_uv = std::any_of(b.uv.begin(), b.uv.end(), [](uint32_t u) { return u != kObjNone; });
  const bool any_normal = std::any_of(b.normal.begin(), b.normal.end(), [](uint32_t n) { return n != kObjNone; });
  if (any_uv) {
    look.uvs.assign(2 * S, 0.0f);
    for (size_t s = 0; s < S; ++s)
      if (b.uv[s] != kObjNone)
        look.uvs[2 * s] = mesh->uvs[2 * size_t(b.uv[s])], look.uvs[2 * s + 1] = 1.0f - mesh->uvs[2 * size_t(b.uv[s]) + 1];
  }
  // Normals: the file's where it gives them, else smooth ones over its positions (one per v).
  const std::vector<float> smooth = smooth_normals(mesh->positions, mesh->triangles);
  look.normals.resize(3 * S);
  for (size_t s = 0; s < S; ++s) {
    if (any_normal && b.normal[s] != kObjNone) std::copy_n(&mesh->normals[3 * size_t(b.normal[s])], 3, &look.normals[3 * s]);
    else std::copy_n(&smooth[3 * size_t(b.position[s])], 3, &look.normals[3 * s]);
    normalize3(&look.normals[3 * s]);
  }
  std::map<std::string, MtlEntry> library;
  for (const std::string& lib : mesh->material_libraries) {
    const std::string file = (fs::path(source).parent_path() / lib).string();
    if (Status st = read_mtl(file, library); !st) return Error{st.message() + " (named by mtllib in " + source + ")"};
  }
  std::map<std::string, int> images;
  for (const std::string& name : mesh->materials) {
    LookMaterial m;
    m.name = name;
    auto it = library.find(name);
    if (it != library.end()) {
      for (int c = 0; c < 3; ++c) m.base_color[c] = it->second.kd[c];
      m.base_color[3] = it->second.d;
      if (!it->second.map_kd.empty()) {
        m.base_color_image = add_image(look, it->second.map_kd, images);
        if (m.base_color_image < 0)
          return Error{it->second.map_kd + ": the texture of material '" + name + "' cannot be read"};
        if (look.images[size_t(m.base_color_image)].mime_type.empty())
          return Error{it->second.map_kd + ": the texture of material '" + name + "' is neither PNG nor JPEG"};
      }
    }
    look.materials.push_back(std::move(m));
  }
  look.triangle_materials = mesh->triangle_materials;
  return {};
}

detail::Mat4 node_local(const tinygltf::Node& node) {
  if (node.matrix.size() == 16) {
    detail::Mat4 m;
    std::copy_n(node.matrix.begin(), 16, m.begin());
    return m;
  }
  detail::Vec3 t{0, 0, 0}, s{1, 1, 1};
  detail::Quat r{0, 0, 0, 1};
  if (node.translation.size() == 3) std::copy_n(node.translation.begin(), 3, t.begin());
  if (node.rotation.size() == 4) std::copy_n(node.rotation.begin(), 4, r.begin());
  if (node.scale.size() == 3) std::copy_n(node.scale.begin(), 3, s.begin());
  return detail::compose_trs(t, r, s);
}

}  // namespace

namespace detail {

Result<std::vector<Mat4>> gltf_rest_world(const tinygltf::Model& m, const std::string& path) {
  const size_t N = m.nodes.size();
  std::vector<int> parent(N, -1);
  for (size_t n = 0; n < N; ++n)
    for (int c : m.nodes[n].children) {
      if (c < 0 || size_t(c) >= N || parent[size_t(c)] != -1 || size_t(c) == n)
        return Error{path + ": node hierarchy is not a tree (node " + std::to_string(c) + ")"};
      parent[size_t(c)] = int(n);
    }
  std::vector<Mat4> world(N);
  for (size_t n = 0; n < N; ++n) {
    Mat4 w = node_local(m.nodes[n]);
    size_t steps = 0;
    for (int a = parent[n]; a >= 0; a = parent[size_t(a)]) {
      if (++steps > N) return Error{path + ": node hierarchy has a cycle"};
      w = mul(node_local(m.nodes[size_t(a)]), w);
    }
    world[n] = w;
  }
  return world;
}

}  // namespace detail

namespace {

Status read_gltf_look(const std::string& source, SourceLook& look) {
  std::vector<std::vector<uint8_t>> images;
  auto model = detail::load_gltf_model(source, &images);
  if (!model) return Error{model.message()};
  const tinygltf::Model& m = *model;
  auto world = detail::gltf_rest_world(m, source);
  if (!world) return Error{world.message()};
  bool all_normals = true, any_uv = false;
  struct Read {
    std::vector<double> positions, normals, uvs, indices;
  };
  std::vector<Read> reads;
  for (const SourcePart& part : look.link.parts) {
    const std::string what = source + ": node " + std::to_string(part.node) + " primitive " + std::to_string(part.primitive);
    if (part.node >= m.nodes.size() || m.nodes[part.node].mesh != int(part.mesh) || part.mesh >= m.meshes.size() ||
        part.primitive >= m.meshes[part.mesh].primitives.size())
      return Error{what + ": not in the file (the rig was encoded from another version of it)"};
    const auto& prim = m.meshes[part.mesh].primitives[part.primitive];
    Read r;
    auto attribute = [&](const char* name, std::vector<double>& out) -> Status {
      auto it = prim.attributes.find(name);
      if (it == prim.attributes.end()) return {};
      auto v = detail::read_accessor(m, it->second, what + " " + name);
      if (!v) return Error{v.message()};
      out = std::move(*v);
      return {};
    };
    if (Status st = attribute("POSITION", r.positions); !st) return st;
    if (Status st = attribute("NORMAL", r.normals); !st) return st;
    if (Status st = attribute("TEXCOORD_0", r.uvs); !st) return st;
    if (r.positions.size() != 3 * size_t(part.vertex_count))
      return Error{what + ": has " + std::to_string(r.positions.size() / 3) + " vertices, where the rig's link has " +
                   std::to_string(part.vertex_count)};
    all_normals = all_normals && r.normals.size() == r.positions.size();
    any_uv = any_uv || r.uvs.size() == 2 * size_t(part.vertex_count);
    if (prim.indices >= 0) {
      auto idx = detail::read_accessor(m, prim.indices, what + " indices");
      if (!idx) return Error{idx.message()};
      r.indices = std::move(*idx);
    } else {
      r.indices.resize(part.vertex_count);
      for (size_t v = 0; v < r.indices.size(); ++v) r.indices[v] = double(v);
    }
    if (r.indices.size() % 3) return Error{what + ": index count is not a multiple of 3"};
    reads.push_back(std::move(r));
  }
  size_t first = 0;
  for (size_t p = 0; p < reads.size(); ++p) {
    const SourcePart& part = look.link.parts[p];
    const Read& r = reads[p];
    const tinygltf::Node& node = m.nodes[part.node];
    // As the bake has it: a skinned primitive as stored, any other under its node's rest transform.
    const detail::Mat4 w = node.skin >= 0 ? detail::identity4() : (*world)[part.node];
    detail::Mat4 normal_matrix = detail::identity4(), inverse;
    if (detail::invert_affine(w, inverse))
      for (int rr = 0; rr < 3; ++rr)
        for (int c = 0; c < 3; ++c) normal_matrix[size_t(c * 4 + rr)] = inverse[size_t(rr * 4 + c)];
    for (size_t v = 0; v < part.vertex_count; ++v) {
      const detail::Vec3 q = detail::transform_point(w, &r.positions[3 * v]);
      for (int c = 0; c < 3; ++c) look.positions.push_back(float(q[size_t(c)]));
      if (all_normals) {
        const double n[3] = {r.normals[3 * v], r.normals[3 * v + 1], r.normals[3 * v + 2]};
        float out[3];
        for (int c = 0; c < 3; ++c)
          out[c] = float(normal_matrix[size_t(c)] * n[0] + normal_matrix[size_t(4 + c)] * n[1] + normal_matrix[size_t(8 + c)] * n[2]);
        normalize3(out);
        look.normals.insert(look.normals.end(), out, out + 3);
      }
      if (any_uv) {
        const bool has = r.uvs.size() == 2 * size_t(part.vertex_count);
        look.uvs.push_back(has ? float(r.uvs[2 * v]) : 0.0f);
        look.uvs.push_back(has ? float(r.uvs[2 * v + 1]) : 0.0f);
      }
    }
    const auto& prim = m.meshes[part.mesh].primitives[part.primitive];
    for (double i : r.indices) {
      if (!(i >= 0 && i < double(part.vertex_count))) return Error{source + ": an index is out of range"};
      look.triangles.push_back(uint32_t(first + size_t(i)));
    }
    look.triangle_materials.insert(look.triangle_materials.end(), r.indices.size() / 3,
                                   prim.material >= 0 && size_t(prim.material) < m.materials.size() ? uint32_t(prim.material) : kNoMaterial);
    first += part.vertex_count;
  }
  for (size_t n = 0; n < m.images.size(); ++n) {
    LookImage image;
    image.name = !m.images[n].name.empty() ? m.images[n].name : !m.images[n].uri.empty() && m.images[n].uri.rfind("data:", 0) != 0
                                                                    ? m.images[n].uri
                                                                    : "image " + std::to_string(n);
    image.bytes = std::move(images[n]);
    image.mime_type = sniff_image(image.bytes);
    look.images.push_back(std::move(image));
  }
  for (const tinygltf::Material& src : m.materials) {
    LookMaterial mat;
    mat.name = src.name;
    for (size_t c = 0; c < 4 && c < src.pbrMetallicRoughness.baseColorFactor.size(); ++c)
      mat.base_color[c] = float(src.pbrMetallicRoughness.baseColorFactor[c]);
    const int tex = src.pbrMetallicRoughness.baseColorTexture.index;
    if (tex >= 0 && size_t(tex) < m.textures.size()) {
      const int img = m.textures[size_t(tex)].source;
      if (img >= 0 && size_t(img) < look.images.size() && !look.images[size_t(img)].bytes.empty()) mat.base_color_image = img;
    }
    look.materials.push_back(std::move(mat));
  }
  return {};
}

}  // namespace

Result<SourceLink> read_source_link(const std::string& path) {
  if (lower_extension(path) == ".obj") {
    auto mesh = read_obj(path, true);
    if (!mesh) return mesh.error();
    SourceLink link = obj_source_link(*mesh, path);
    if (Status st = stamp_source(link, path); !st) return Error{st.message()};
    return link;
  }
  if (!is_gltf(path) && !is_assimp_input(path)) return Error{path + ": a source must be a .gltf, .glb, .obj, .fbx or .dae file"};
  auto anim = load_mesh_animation(path);
  if (!anim) return anim.error();
  return std::move(anim->source);
}

Result<SourceLink> link_for(const Rig& rig, const std::string& source) {
  if (rig.source.empty()) return read_source_link(source);
  SourceLink link = rig.source;
  if (Status st = stamp_source(link, source); !st) return Error{st.message()};
  return link;
}

Result<SourceLook> read_source_look(const std::string& source, const SourceLink& link, const Rig& rig) {
  SourceLook look;
  look.path = source;
  look.gltf = is_gltf(source);
  look.link = link;
  if (Status st = check_source_link(link, rig.vertex_count()); !st) return Error{source + ": " + st.message()};
  Status read;
  if (look.gltf) read = read_gltf_look(source, look);
  else if (is_assimp_input(source)) read = read_assimp_look(source, look);
  else if (lower_extension(source) == ".obj") read = read_obj_look(source, look);
  else return Error{source + ": a source must be a .gltf, .glb, .obj, .fbx or .dae file"};
  if (!read) return Error{read.message()};
  const size_t S = look.positions.size() / 3;
  if (S != link.source_vertex_count(rig.vertex_count()))
    return Error{source + ": has " + std::to_string(S) + " vertices, where the rig's link has " +
                 std::to_string(link.source_vertex_count(rig.vertex_count()))};
  std::vector<uint32_t> mapped(look.triangles.size());
  for (size_t n = 0; n < mapped.size(); ++n) mapped[n] = link.rig_vertex(look.triangles[n]);
  if (!same_triangles(mapped, rig.triangles))
    return Error{source + ": its triangles are not the rig's (the rig was encoded from another mesh)"};
  return look;
}

Result<RigCorners> match_rig_triangles(const SourceLook& look, const Rig& rig) {
  // Key: the mapped triangle rotated to start at its smallest vertex.
  auto canonical = [](std::array<uint32_t, 3> t) {
    const int r = t[0] <= t[1] && t[0] <= t[2] ? 0 : t[1] <= t[2] ? 1 : 2;
    return std::array<uint32_t, 3>{t[size_t(r)], t[size_t(r + 1) % 3], t[size_t(r + 2) % 3]};
  };
  std::map<std::array<uint32_t, 3>, std::vector<uint32_t>> by_key;
  const size_t Ts = look.triangles.size() / 3;
  for (size_t t = Ts; t-- > 0;) {
    const std::array<uint32_t, 3> m = {look.link.rig_vertex(look.triangles[3 * t]), look.link.rig_vertex(look.triangles[3 * t + 1]),
                                       look.link.rig_vertex(look.triangles[3 * t + 2])};
    by_key[canonical(m)].push_back(uint32_t(t));
  }
  const size_t T = rig.triangle_count();
  RigCorners out{std::vector<uint32_t>(3 * T, 0u), std::vector<uint32_t>(T, 0u)};
  for (size_t t = 0; t < T; ++t) {
    const std::array<uint32_t, 3> r = {rig.triangles[3 * t], rig.triangles[3 * t + 1], rig.triangles[3 * t + 2]};
    auto it = by_key.find(canonical(r));
    if (it == by_key.end() || it->second.empty())
      return Error{look.path + ": no source triangle maps onto rig triangle " + std::to_string(t)};
    const uint32_t s = it->second.back();
    it->second.pop_back();
    out.triangles[t] = s;
    for (int c = 0; c < 3; ++c)
      for (int k = 0; k < 3; ++k)
        if (look.link.rig_vertex(look.triangles[3 * s + size_t(k)]) == r[size_t(c)]) {
          out.corners[3 * t + size_t(c)] = look.triangles[3 * s + size_t(k)];
          break;
        }
  }
  return out;
}

}  // namespace ossify
