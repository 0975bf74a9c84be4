#include "ossify/formats/obj_mesh.h"

#include <charconv>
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

Result<ObjMesh> parse_obj(std::string_view text, const std::string& source_name) {
  ObjMesh mesh;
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
    } else if (kw == "f") {
      corners.clear();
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
      }
      if (corners.size() < 3)
        return Error{where(source_name, line) + "face has " + std::to_string(corners.size()) +
                     " corners; at least 3 are needed"};
      for (size_t m = 1; m + 1 < corners.size(); ++m) {
        mesh.triangles.insert(mesh.triangles.end(), {corners[0], corners[m], corners[m + 1]});
        mesh.triangle_lines.push_back(uint32_t(line));
      }
    }
    // vn, vt, vp, o, g, s, l, usemtl, mtllib and unknown statements carry nothing we need.
  }
  if (mesh.positions.empty()) return Error{source_name + ": no vertices"};
  return mesh;
}

Result<ObjMesh> read_obj(const std::string& path) {
  auto text = read_file(path);
  if (!text) return text.error();
  return parse_obj(*text, path);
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
