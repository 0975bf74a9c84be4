// The encoder's output and the runtime's input: a rest mesh, a skin of at most 4 convex weights per
// vertex, a bone hierarchy, and per-frame rigid bone transforms.
// Index letters: i vertex, j bone, k frame.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "ossify/formats/clip.h"
#include "ossify/formats/source_link.h"

namespace ossify {

inline constexpr int kMaxInfluences = 4;

struct Rig {
  // Rest mesh.
  std::vector<float> rest_positions;  // V x 3
  std::vector<uint32_t> triangles;    // T x 3

  // Skin: slot s of vertex i is (skin_bones[i*4+s], skin_weights[i*4+s]). Unused slots have weight 0
  // and bone 0. Weights are >= 0 and sum to 1 per vertex.
  std::vector<uint16_t> skin_bones;   // V x 4
  std::vector<float> skin_weights;    // V x 4

  // Skeleton, in topological order: parents[j] < j, and parents[root] = -1.
  std::vector<int32_t> parents;       // J
  std::vector<float> joints;          // J x 3, rest joint position of bone j (where it meets its parent)
  std::vector<std::string> bone_names;  // J

  // Tracks, global from rest to frame k: p' = R_jk p + t_jk. Quaternions are (x, y, z, w), unit.
  std::vector<float> rotations;       // F x J x 4, frame-major
  std::vector<float> translations;    // F x J x 3, frame-major

  float fps = 30.0f;             // of the first clip
  // The clips, back to back over the F frames (check_clips); empty: one clip of every frame,
  // named source_name, at fps. Each clip plays on its own: nothing interpolates across a boundary.
  std::vector<Clip> clips;
  std::string source_name;       // the input the rig was encoded from (its file or folder name)
  std::string encoder_settings;  // free text, for example "bones=30 refine=40 max_influences=4"
  // The file the rig was encoded from and how its vertex buffers map onto the rig (file version 8;
  // empty for older files and for inputs without one).
  SourceLink source;

  size_t vertex_count() const { return rest_positions.size() / 3; }
  size_t triangle_count() const { return triangles.size() / 3; }
  size_t bone_count() const { return parents.size(); }
  size_t frame_count() const { return bone_count() == 0 ? 0 : rotations.size() / (4 * bone_count()); }
  // `clips`, or the one clip of every frame.
  std::vector<Clip> clip_list() const { return clip_table(clips, source_name, fps, frame_count()); }
};

}  // namespace ossify
