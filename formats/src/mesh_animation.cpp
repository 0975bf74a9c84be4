#include "ossify/formats/mesh_animation.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

namespace ossify {

void bounding_box(std::span<const float> positions, double lo[3], double hi[3]) {
  for (int c = 0; c < 3; ++c) {
    lo[c] = std::numeric_limits<double>::infinity();
    hi[c] = -lo[c];
  }
  for (size_t i = 0; i + 2 < positions.size(); i += 3)
    for (int c = 0; c < 3; ++c) {
      lo[c] = std::min(lo[c], double(positions[i + c]));
      hi[c] = std::max(hi[c], double(positions[i + c]));
    }
}

double bounding_box_diagonal(std::span<const float> positions) {
  if (positions.size() < 3) return 0.0;
  double lo[3], hi[3];
  bounding_box(positions, lo, hi);
  double d2 = 0;
  for (int c = 0; c < 3; ++c) d2 += (hi[c] - lo[c]) * (hi[c] - lo[c]);
  return std::sqrt(d2);
}

}  // namespace ossify

namespace ossify {
namespace {

// The triangles as a sorted list of triples, each rotated to start at its smallest index: equal
// for two meshes whose triangles differ only in order and rotation.
std::vector<std::array<uint32_t, 3>> canonical_triangles(std::span<const uint32_t> t) {
  std::vector<std::array<uint32_t, 3>> out;
  out.reserve(t.size() / 3);
  for (size_t n = 0; n + 2 < t.size(); n += 3) {
    std::array<uint32_t, 3> a{t[n], t[n + 1], t[n + 2]};
    std::rotate(a.begin(), std::min_element(a.begin(), a.end()), a.end());
    out.push_back(a);
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

bool same_triangles(std::span<const uint32_t> a, std::span<const uint32_t> b) {
  return a.size() == b.size() && canonical_triangles(a) == canonical_triangles(b);
}

Result<MeshAnimation> join_clips(std::vector<MeshAnimation> parts) {
  if (parts.empty()) return Error{"no animations to join"};
  MeshAnimation out = std::move(parts[0]);
  std::vector<Clip> clips = out.clip_list();
  if (parts.size() == 1) {
    out.clips = std::move(clips);
    return out;
  }
  const auto triangles = canonical_triangles(out.triangles);
  for (size_t p = 1; p < parts.size(); ++p) {
    MeshAnimation& part = parts[p];
    if (part.vertex_count() != out.vertex_count())
      return Error{part.name + ": " + std::to_string(part.vertex_count()) + " vertices, where " + out.name + " has " +
                   std::to_string(out.vertex_count())};
    if (canonical_triangles(part.triangles) != triangles)
      return Error{part.name + ": its triangles differ from " + out.name + "'s"};
    const size_t first = out.frame_count();
    for (Clip c : part.clip_list()) {
      c.first_frame += first;
      clips.push_back(std::move(c));
    }
    out.frames.insert(out.frames.end(), part.frames.begin(), part.frames.end());
    std::vector<float>().swap(part.frames);
  }
  out.clips = std::move(clips);
  return out;
}

}  // namespace ossify
