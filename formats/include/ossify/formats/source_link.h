// The link from a rig back to the file it was encoded from: which file (path and fingerprint) and
// how that file's own vertex buffers map onto the rig's vertices. With it a game skins the
// source's vertex buffers in their own order, and `ossify export` writes the source's look
// (texture coordinates, normals, materials, textures) around the rig's skin.
// Index letters: i rig vertex, s source vertex.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "ossify/formats/result.h"

namespace ossify {

// One vertex buffer of the source, in the order the reader met them: a glTF primitive (node,
// mesh and primitive index), or the one buffer of an OBJ file (all zero). Its vertices are the
// next `vertex_count` source vertices.
struct SourcePart {
  uint32_t node = 0, mesh = 0, primitive = 0, vertex_count = 0;
  bool operator==(const SourcePart&) const = default;
};

struct SourceLink {
  std::string path;             // absolute path of the source file; empty: no link
  uint64_t file_bytes = 0;      // its size and CRC-32 when it was read, to tell a changed file
  uint32_t file_crc32 = 0;
  std::vector<SourcePart> parts;  // the source's vertex buffers; their counts sum to S
  // S: the rig vertex each source vertex became (welding, an OBJ's v/vt/vn corners). Empty when
  // the source's vertices are the rig's, one for one (S = V).
  std::vector<uint32_t> vertices;

  bool empty() const { return path.empty(); }
  size_t source_vertex_count(size_t rig_vertices) const {
    return vertices.empty() ? rig_vertices : vertices.size();
  }
  // The rig vertex of source vertex s < source_vertex_count().
  uint32_t rig_vertex(size_t s) const { return vertices.empty() ? uint32_t(s) : vertices[s]; }
  bool operator==(const SourceLink&) const = default;
};

// The size and CRC-32 of the file at `path`. Errors name the path.
Status fingerprint_file(const std::string& path, uint64_t& bytes, uint32_t& crc);

// `link` with `path` made absolute and its fingerprint taken now.
Status stamp_source(SourceLink& link, const std::string& path);

// Whether `link` is sound for a rig of `rig_vertices` vertices: the parts' counts sum to S, and
// every mapped vertex is < rig_vertices. The error says which rule fails.
Status check_source_link(const SourceLink& link, size_t rig_vertices);

// Whether the linked file is still where it was, with the same size and CRC-32. The error names
// the file and says whether it is missing or changed.
Status source_unchanged(const SourceLink& link);

// Expands per-rig-vertex data (V x stride) to the source's vertex order (S x stride): what a game
// skins its own vertex buffers with. `out` holds S x stride.
template <class T>
void to_source_order(const SourceLink& link, std::span<const T> rig_data, size_t stride, std::span<T> out) {
  const size_t S = out.size() / stride;
  for (size_t s = 0; s < S; ++s) {
    const size_t i = link.rig_vertex(s);
    for (size_t c = 0; c < stride; ++c) out[s * stride + c] = rig_data[i * stride + c];
  }
}

}  // namespace ossify
