// A source file's look, read back for the exports: its vertex buffer's texture coordinates and
// normals, its triangles' materials, and the images of their base colour textures. The glTF
// export of a glTF source copies the source itself (every attribute, material and texture); this
// neutral form serves the OBJ, FBX and Collada sources and the Maya and Blender scripts.
// Index letters: i rig vertex, s source vertex, t triangle.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "ossify/formats/result.h"
#include "ossify/formats/rig.h"
#include "ossify/formats/source_link.h"

namespace ossify {

inline constexpr uint32_t kNoMaterial = 0xffffffffu;

struct LookImage {
  std::string name;            // the file name or the glTF image's name
  std::string mime_type;       // image/png or image/jpeg
  std::vector<uint8_t> bytes;  // the encoded image, as the source holds it
};

struct LookMaterial {
  std::string name;
  float base_color[4] = {1, 1, 1, 1};  // linear RGBA (glTF baseColorFactor; OBJ Kd and d)
  int base_color_image = -1;           // index into SourceLook::images, or −1
};

struct SourceLook {
  std::string path;                 // the file read
  bool gltf = false;                // a .gltf/.glb (else an OBJ, FBX or Collada file)
  SourceLink link;                  // the source's vertices → the rig's (its path is `path`)
  std::vector<float> positions;     // S x 3, the source's rest positions, as the rig's input had them
  std::vector<float> normals;       // S x 3, unit; empty when the source has none
  std::vector<float> uvs;           // S x 2, glTF's convention (origin at the top left); empty: none
  std::vector<uint32_t> triangles;  // Ts x 3, in source vertices
  std::vector<uint32_t> triangle_materials;  // Ts: index into materials, or kNoMaterial
  std::vector<LookMaterial> materials;
  std::vector<LookImage> images;
};

// The link a source file gets from the readers (load_mesh_animation with default options, no
// weld), stamped: for sources of rigs that carry no link (files before version 8).
Result<SourceLink> read_source_link(const std::string& path);

// The link that applies when `source` is the rig's source: the rig's own (with `source` as its
// path) when it has one, else read_source_link(source).
Result<SourceLink> link_for(const Rig& rig, const std::string& source);

// Reads the look of `source` (.gltf, .glb, .obj, .fbx or .dae) under `link` and checks that it is the rig's:
// the same vertex count per part, and the source's triangles, mapped through the link, the rig's
// triangles (in any order and rotation). Errors name the file and what differs. An OBJ's
// materials come from its mtllib files, beside it; an image that cannot be read is an error.
Result<SourceLook> read_source_look(const std::string& source, const SourceLink& link, const Rig& rig);

// Each rig triangle's counterpart in the source: the source triangle that maps onto it, rotated
// to match, so that corner c of rig triangle t is source vertex corners[3t + c]. Fails when some
// rig triangle has none.
struct RigCorners {
  std::vector<uint32_t> corners;    // T x 3, source vertices
  std::vector<uint32_t> triangles;  // T, source triangles
};
Result<RigCorners> match_rig_triangles(const SourceLook& look, const Rig& rig);

}  // namespace ossify
