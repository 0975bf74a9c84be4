#include "ossify/formats/obj_mesh.h"

#include <algorithm>
#include <charconv>
#include <map>
#include <tuple>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "ossify/formats/atomic_file.h"

namespace ossify {

namespace {

// A cursor over one line of the file. The parser never allocates per token.
struct Cursor {
  const char* p;
  const char* end;

  void skip_space() {
    while (p < end && (*p == ' ' || *p == '\t' || *p == '\r')) ++p;
  }
  bool at_end() {
    skip_space();
    return p >= end;
  }
  std::string_view token() {
    skip_space();
    const char* b = p;
    while (p < end && *p != ' ' && *p != '\t' && *p != '\r') ++p;
    return {b, size_t(p - b)};
  }
};

bool parse_float(std::string_view s, float& out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && ptr == s.data() + s.size();
}

bool parse_int(std::string_view s, long& out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && ptr == s.data() + s.size();
}

std::string where(const std::string& name, size_t line) { return name + ":" + std::to_string(line) + ": "; }

}  // namespace

Result<ObjMesh> parse_obj(std::string_view text, const std::string& source_name, bool look) {
  ObjMesh mesh;
  std::vector<uint32_t> corner_uv, corner_normal;
  uint32_t material = kObjNone;
  mesh.positions.reserve(text.size() / 24);
  mesh.triangles.reserve(text.size() / 16);
  std::vector<uint32_t> corners;
  const char* p = text.data();
  const char* end = p + text.size();
  size_t line = 0;
  while (p < end) {
    ++line;
    const char* eol = static_cast<const char*>(memchr(p, '\n', size_t(end - p)));
    if (!eol) eol = end;
    Cursor c{p, eol};
    p = eol + 1;
    c.skip_space();
    if (c.p >= c.end || *c.p == '#') continue;
    std::string_view kw = c.token();
    if (kw == "v") {
      for (int axis = 0; axis < 3; ++axis) {
        std::string_view t = c.token();
        float value;
        if (t.empty()) return Error{where(source_name, line) + "vertex has fewer than 3 coordinates"};
        if (!parse_float(t, value))
          return Error{where(source_name, line) + "malformed coordinate '" + std::string(t) + "'"};
        if (!std::isfinite(value))
          return Error{where(source_name, line) + "coordinate is NaN or Inf ('" + std::string(t) + "')"};
        mesh.positions.push_back(value);
      }
      // An optional w or vertex colour may follow; it is ignored.
    } else if (look && (kw == "vt" || kw == "vn")) {
      const int n = kw == "vt" ? 2 : 3;
      std::vector<float>& out = kw == "vt" ? mesh.uvs : mesh.normals;
      for (int axis = 0; axis < n; ++axis) {
        std::string_view t = c.token();
        float value = 0;
        // A vt may give u alone; v then defaults to 0.
        if (t.empty() && kw == "vt" && axis == 1) {
          out.push_back(0.0f);
          continue;
        }
        if (t.empty()) return Error{where(source_name, line) + std::string(kw) + " has fewer than " + std::to_string(n) + " values"};
        if (!parse_float(t, value) || !std::isfinite(value))
          return Error{where(source_name, line) + "malformed " + std::string(kw) + " value '" + std::string(t) + "'"};
        out.push_back(value);
      }
    } else if (look && kw == "usemtl") {
      const std::string name(c.token());
      auto it = std::find(mesh.materials.begin(), mesh.materials.end(), name);
      material = uint32_t(it - mesh.materials.begin());
      if (it == mesh.materials.end()) mesh.materials.push_back(name);
    } else if (look && kw == "mtllib") {
      while (!c.at_end()) mesh.material_libraries.emplace_back(c.token());
    } else if (kw == "f") {
      corners.clear();
      corner_uv.clear();
      corner_normal.clear();
      const long vertex_count = long(mesh.positions.size() / 3);
      while (!c.at_end()) {
        std::string_view t = c.token();
        std::string_view first = t.substr(0, t.find('/'));
        long index;
        if (!parse_int(first, index))
          return Error{where(source_name, line) + "malformed face corner '" + std::string(t) + "'"};
        // Negative indices count back from the last vertex defined so far.
        long resolved = index > 0 ? index - 1 : vertex_count + index;
        if (index == 0 || resolved < 0 || resolved >= vertex_count)
          return Error{where(source_name, line) + "face index " + std::to_string(index) +
                       " is out of range (" + std::to_string(vertex_count) + " vertices so far)"};
        corners.push_back(uint32_t(resolved));
        if (look) {
          // The corner's vt and vn: a/b, a//c or a/b/c; either may be absent.
          uint32_t ids[2] = {kObjNone, kObjNone};
          const size_t counts[2] = {mesh.uvs.size() / 2, mesh.normals.size() / 3};
          size_t slash = t.find('/');
          for (int part = 0; part < 2 && slash != std::string_view::npos; ++part) {
            std::string_view rest = t.substr(slash + 1);
            const size_t next = rest.find('/');
            std::string_view field = rest.substr(0, next);
            slash = next == std::string_view::npos ? next : slash + 1 + next;
            if (field.empty()) continue;
            long k;
            if (!parse_int(field, k))
              return Error{where(source_name, line) + "malformed face corner '" + std::string(t) + "'"};
            const long r = k > 0 ? k - 1 : long(counts[part]) + k;
            if (k == 0 || r < 0 || r >= long(counts[part]))
              return Error{where(source_name, line) + (part ? "normal" : "texture coordinate") + " index " +
                           std::to_string(k) + " is out of range (" + std::to_string(counts[part]) + " so far)"};
            ids[part] = uint32_t(r);
          }
          corner_uv.push_back(ids[0]);
          corner_normal.push_back(ids[1]);
        }
      }
      if (corners.size() < 3)
        return Error{where(source_name, line) + "face has " + std::to_string(corners.size()) +
                     " corners; at least 3 are needed"};
      for (size_t m = 1; m + 1 < corners.size(); ++m) {
        mesh.triangles.insert(mesh.triangles.end(), {corners[0], corners[m], corners[m + 1]});
        mesh.triangle_lines.push_back(uint32_t(line));
        if (look) {
          mesh.corner_uvs.insert(mesh.corner_uvs.end(), {corner_uv[0], corner_uv[m], corner_uv[m + 1]});
          mesh.corner_normals.insert(mesh.corner_normals.end(), {corner_normal[0], corner_normal[m], corner_normal[m + 1]});
          mesh.triangle_materials.push_back(material);
        }
      }
    }
    // vn, vt, vp, o, g, s, l, usemtl, mtllib and unknown statements carry nothing we need.
  }
  if (mesh.positions.empty()) return Error{source_name + ": no vertices"};
  return mesh;
}

Result<ObjMesh> read_obj(const std::string& path, bool look) {
  auto text = read_file(path);
  if (!text) return text.error();
  return parse_obj(*text, path, look);
}

ObjVertexBuffer obj_vertex_buffer(const ObjMesh& mesh) {
  ObjVertexBuffer b;
  const size_t V = mesh.positions.size() / 3;
  bool plain = true;
  for (size_t n = 0; n < mesh.corner_uvs.size() && plain; ++n) plain = mesh.corner_uvs[n] == kObjNone && mesh.corner_normals[n] == kObjNone;
  if (plain || mesh.corner_uvs.size() != mesh.triangles.size()) {
    b.position.resize(V);
    for (size_t i = 0; i < V; ++i) b.position[i] = uint32_t(i);
    b.uv.assign(V, kObjNone);
    b.normal.assign(V, kObjNone);
    b.corners = mesh.triangles;
    return b;
  }
  // No seams (each v always with the same vt and vn): the v list itself, with each v's own.
  {
    std::vector<uint32_t> uv(V, kObjNone), normal(V, kObjNone);
    std::vector<char> used(V, 0);
    bool seamless = true;
    for (size_t n = 0; n < mesh.triangles.size() && seamless; ++n) {
      const uint32_t v = mesh.triangles[n];
      if (!used[v]) used[v] = 1, uv[v] = mesh.corner_uvs[n], normal[v] = mesh.corner_normals[n];
      seamless = uv[v] == mesh.corner_uvs[n] && normal[v] == mesh.corner_normals[n];
    }
    if (seamless) {
      b.position.resize(V);
      for (size_t i = 0; i < V; ++i) b.position[i] = uint32_t(i);
      b.uv = std::move(uv);
      b.normal = std::move(normal);
      b.corners = mesh.triangles;
      return b;
    }
  }
  std::map<std::tuple<uint32_t, uint32_t, uint32_t>, uint32_t> index;
  b.corners.resize(mesh.triangles.size());
  for (size_t n = 0; n < mesh.triangles.size(); ++n) {
    const auto key = std::tuple{mesh.triangles[n], mesh.corner_uvs[n], mesh.corner_normals[n]};
    auto [it, fresh] = index.emplace(key, uint32_t(b.position.size()));
    if (fresh) {
      b.position.push_back(mesh.triangles[n]);
      b.uv.push_back(mesh.corner_uvs[n]);
      b.normal.push_back(mesh.corner_normals[n]);
    }
    b.corners[n] = it->second;
  }
  return b;
}

SourceLink obj_source_link(const ObjMesh& mesh, const std::string& path) {
  SourceLink link;
  link.path = path;
  ObjVertexBuffer b = obj_vertex_buffer(mesh);
  link.parts = {SourcePart{0, 0, 0, uint32_t(b.position.size())}};
  bool identity = b.position.size() == mesh.positions.size() / 3;
  for (size_t s = 0; s < b.position.size() && identity; ++s) identity = b.position[s] == s;
  if (!identity) link.vertices = std::move(b.position);
  return link;
}

std::string format_obj(std::span<const float> positions, std::span<const uint32_t> triangles) {
  std::string out;
  out.reserve(positions.size() * 14 + triangles.size() * 8);
  char buf[96];
  for (size_t i = 0; i + 2 < positions.size(); i += 3) {
    int n = std::snprintf(buf, sizeof buf, "v %.9g %.9g %.9g\n", positions[i], positions[i + 1], positions[i + 2]);
    out.append(buf, size_t(n));
  }
  for (size_t t = 0; t + 2 < triangles.size(); t += 3) {
    int n = std::snprintf(buf, sizeof buf, "f %u %u %u\n", triangles[t] + 1, triangles[t + 1] + 1, triangles[t + 2] + 1);
    out.append(buf, size_t(n));
  }
  return out;
}

}  // namespace ossify
