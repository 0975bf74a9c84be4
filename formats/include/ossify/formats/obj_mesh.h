// Wavefront OBJ: one mesh per file. Only geometry is kept (v and f); vn, vt, groups, materials and
// comments are accepted and ignored.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "ossify/formats/result.h"

namespace ossify {

struct ObjMesh {
  std::vector<float> positions;     // V x 3
  std::vector<uint32_t> triangles;  // T x 3, polygons fan-triangulated from their first corner
  // For each triangle, the 1-based line of the `f` statement it came from (for error messages).
  std::vector<uint32_t> triangle_lines;
};

// Parses OBJ text. Faces may be written a, a/b, a//c or a/b/c, with negative (relative) indices.
// Errors name `source_name` and the line: a malformed number, NaN or Inf, an index of 0 or out of
// range, a face with fewer than 3 corners.
Result<ObjMesh> parse_obj(std::string_view text, const std::string& source_name);

// Reads and parses one OBJ file.
Result<ObjMesh> read_obj(const std::string& path);

// OBJ text for V x 3 positions and T x 3 triangles (0-based in memory, 1-based in the text). Floats
// are printed with 9 significant digits, so reading back is exact.
std::string format_obj(std::span<const float> positions, std::span<const uint32_t> triangles);

}  // namespace ossify
