#include "ossify/formats/weld.h"

#include <bit>
#include <cstring>
#include <unordered_map>

namespace ossify {

namespace {
uint32_t canonical_bits(float f) { return f == 0.0f ? 0u : std::bit_cast<uint32_t>(f); }
}  // namespace

WeldResult weld_coincident_vertices(const MeshAnimation& a) {
  const size_t V = a.vertex_count(), F = a.frame_count();
  // A vertex's identity is its whole trajectory: rest plus every frame.
  auto coord = [&](size_t i, size_t k, int c) -> float {
    return k == 0 ? a.rest[3 * i + size_t(c)] : a.frames[((k - 1) * V + i) * 3 + size_t(c)];
  };
  std::vector<uint64_t> hashes(V);
  for (size_t i = 0; i < V; ++i) {
    uint64_t h = 1469598103934665603ull;
    for (size_t k = 0; k <= F; ++k)
      for (int c = 0; c < 3; ++c) h = (h ^ canonical_bits(coord(i, k, c))) * 1099511628211ull;
    hashes[i] = h;
  }
  WeldResult r;
  r.original_to_welded.resize(V);
  std::unordered_multimap<uint64_t, uint32_t> seen;
  seen.reserve(V);
  for (size_t i = 0; i < V; ++i) {
    uint32_t found = UINT32_MAX;
    auto range = seen.equal_range(hashes[i]);
    for (auto it = range.first; it != range.second && found == UINT32_MAX; ++it) {
      size_t j = r.welded_to_original[it->second];
      bool same = true;
      for (size_t k = 0; k <= F && same; ++k)
        for (int c = 0; c < 3 && same; ++c) same = coord(i, k, c) == coord(j, k, c);
      if (same) found = it->second;
    }
    if (found == UINT32_MAX) {
      found = uint32_t(r.welded_to_original.size());
      r.welded_to_original.push_back(uint32_t(i));
      seen.emplace(hashes[i], found);
    }
    r.original_to_welded[i] = found;
  }
  const size_t W = r.welded_to_original.size();
  MeshAnimation& w = r.animation;
  w.fps = a.fps;
  w.clips = a.clips;
  w.name = a.name;
  w.rest_is_separate = a.rest_is_separate;
  w.rest.resize(W * 3);
  w.frames.resize(F * W * 3);
  for (size_t n = 0; n < W; ++n) {
    size_t i = r.welded_to_original[n];
    std::memcpy(&w.rest[3 * n], &a.rest[3 * i], 12);
    for (size_t k = 0; k < F; ++k) std::memcpy(&w.frames[(k * W + n) * 3], &a.frames[(k * V + i) * 3], 12);
  }
  w.triangles.resize(a.triangles.size());
  for (size_t t = 0; t < a.triangles.size(); ++t) w.triangles[t] = r.original_to_welded[a.triangles[t]];
  // Each source vertex now lands on the welded vertex its own vertex became.
  w.source = a.source;
  if (!a.source.empty() && W < V) {
    const size_t S = a.source.source_vertex_count(V);
    w.source.vertices.resize(S);
    for (size_t s = 0; s < S; ++s) w.source.vertices[s] = r.original_to_welded[a.source.rig_vertex(s)];
  }
  w.reference = a.reference;
  if (a.reference.vertex_joints.size() == 4 * V) {
    w.reference.vertex_joints.resize(4 * W);
    w.reference.vertex_weights.resize(4 * W);
    for (size_t n = 0; n < W; ++n)
      for (int s = 0; s < 4; ++s) {
        w.reference.vertex_joints[4 * n + size_t(s)] = a.reference.vertex_joints[4 * r.welded_to_original[n] + size_t(s)];
        w.reference.vertex_weights[4 * n + size_t(s)] = a.reference.vertex_weights[4 * r.welded_to_original[n] + size_t(s)];
      }
  }
  return r;
}

}  // namespace ossify
