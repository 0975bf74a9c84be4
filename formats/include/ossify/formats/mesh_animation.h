// The encoder's input: one triangle mesh and many frames of its vertex positions.
// Index letters: i vertex, k frame, t triangle.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "ossify/formats/clip.h"
#include "ossify/formats/result.h"
#include "ossify/formats/source_link.h"

namespace ossify {

// The skeleton an input was authored with, when the input carries one (glTF skins). It is the ground
// truth against which extracted skeletons are measured; the encoder never reads it.
struct ReferenceSkeleton {
  std::vector<std::string> joint_names;  // J
  std::vector<int32_t> parents;          // J, -1 for a root; the nearest ancestor that is a joint
  std::vector<float> joint_positions;    // J x 3, world position of each joint at bind
  std::vector<uint16_t> vertex_joints;   // V x 4, joint indices into the arrays above
  std::vector<float> vertex_weights;     // V x 4, normalised to sum to 1
};

struct MeshAnimation {
  std::vector<float> rest;          // V x 3, the bind pose
  std::vector<float> frames;        // F x V x 3, frame-major: frames[(k*V + i)*3 + c]
  std::vector<uint32_t> triangles;  // T x 3, counter-clockwise
  float fps = 30.0f;
  std::string name;                 // source name, for reports and the rig's metadata
  // True when `rest` is a separate mesh (a *-reference.obj, a glTF bind pose), false when it is a
  // copy of frame 0. Metrics are measured over `frames` either way.
  bool rest_is_separate = false;
  ReferenceSkeleton reference;      // empty unless the input had a skeleton
  // Several animations of one mesh, back to back (check_clips); empty: one clip of every frame.
  std::vector<Clip> clips;
  // The file whose look (texture coordinates, materials) the rig can carry to its exports, and how
  // its vertices map onto these; the readers fill it, welding composes its map.
  SourceLink source;

  size_t vertex_count() const { return rest.size() / 3; }
  size_t frame_count() const { return vertex_count() == 0 ? 0 : frames.size() / rest.size(); }
  size_t triangle_count() const { return triangles.size() / 3; }

  // Positions of frame k, V x 3. k < frame_count().
  std::span<const float> frame(size_t k) const {
    return {frames.data() + k * rest.size(), rest.size()};
  }
  std::span<float> frame(size_t k) { return {frames.data() + k * rest.size(), rest.size()}; }
  // `clips`, or the one clip of every frame (named `name`, at `fps`).
  std::vector<Clip> clip_list() const { return clip_table(clips, name, fps, frame_count()); }
};

// Whether two triangle lists hold the same triangles, in any order and rotation.
bool same_triangles(std::span<const uint32_t> a, std::span<const uint32_t> b);

// One animation of several clips: each part becomes one clip (named after the part, at its fps,
// or its own clips where it has them), all over the first part's rest mesh and reference
// skeleton. Parts must have the same vertex count and the same triangles (as sets of vertex
// triples, in any order and rotation); the error names the part by its `name`. Consumes `parts`.
Result<MeshAnimation> join_clips(std::vector<MeshAnimation> parts);

// The axis-aligned bounding box of V x 3 positions, into lo and hi (3 each); +inf and −inf for
// an empty set.
void bounding_box(std::span<const float> positions, double lo[3], double hi[3]);

// Diagonal of the axis-aligned bounding box of V x 3 positions (0 for an empty set). This is the
// `d` of the metric definitions in docs/DESIGN.md §4 when given the rest positions.
double bounding_box_diagonal(std::span<const float> positions);

}  // namespace ossify
