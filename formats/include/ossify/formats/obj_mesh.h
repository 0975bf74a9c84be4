// Wavefront OBJ: one mesh per file. Geometry (v and f) always; with `look`, also the texture
// coordinates (vt), normals (vn), each corner's vt and vn, and the materials (usemtl, mtllib).
// Groups, smoothing and comments are accepted and ignored.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "ossify/formats/result.h"
#include "ossify/formats/source_link.h"

namespace ossify {

inline constexpr uint32_t kObjNone = 0xffffffffu;

struct ObjMesh {
  std::vector<float> positions;     // V x 3
  std::vector<uint32_t> triangles;  // T x 3, polygons fan-triangulated from their first corner
  // For each triangle, the 1-based line of the `f` statement it came from (for error messages).
  std::vector<uint32_t> triangle_lines;
  // Only with `look`:
  std::vector<float> uvs;                      // U x 2, vt as written (v up, OBJ's convention)
  std::vector<float> normals;                  // N x 3, vn as written
  std::vector<uint32_t> corner_uvs;            // T x 3: each corner's vt, or kObjNone
  std::vector<uint32_t> corner_normals;        // T x 3: each corner's vn, or kObjNone
  std::vector<std::string> materials;          // usemtl names, in order of first use
  std::vector<uint32_t> triangle_materials;    // T: index into materials, kObjNone before any usemtl
  std::vector<std::string> material_libraries;  // mtllib file names, as written
};

// Parses OBJ text. Faces may be written a, a/b, a//c or a/b/c, with negative (relative) indices.
// Errors name `source_name` and the line: a malformed number, NaN or Inf, an index of 0 or out of
// range, a face with fewer than 3 corners.
Result<ObjMesh> parse_obj(std::string_view text, const std::string& source_name, bool look = false);

// Reads and parses one OBJ file.
Result<ObjMesh> read_obj(const std::string& path, bool look = false);

// The vertex buffer an importer builds from an OBJ read with `look`: one vertex per distinct
// (v, vt, vn) corner, in order of first use. A mesh without seams (every v always with the same
// vt and vn, or none) keeps its v list (position[s] = s), so that it needs no map.
struct ObjVertexBuffer {
  std::vector<uint32_t> position, uv, normal;  // S: each vertex's v, and its vt and vn or kObjNone
  std::vector<uint32_t> corners;               // T x 3: the buffer vertex of each triangle corner
};
ObjVertexBuffer obj_vertex_buffer(const ObjMesh& mesh);

// The link from a rig of `mesh`'s v list back to the OBJ at `path` (not yet stamped): one part,
// whose vertices are obj_vertex_buffer's, each mapped to its v.
SourceLink obj_source_link(const ObjMesh& mesh, const std::string& path);

// OBJ text for V x 3 positions and T x 3 triangles (0-based in memory, 1-based in the text). Floats
// are printed with 9 significant digits, so reading back is exact.
std::string format_obj(std::span<const float> positions, std::span<const uint32_t> triangles);

}  // namespace ossify
