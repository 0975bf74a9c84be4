// Synthetic animations with known structure, built in the tests.
#pragma once

#include <cmath>
#include <vector>

#include "ossify/formats/mesh_animation.h"

namespace ossify::test {

// A tube along x made of `parts` rigid segments of `rings_per_part` rings each, hinged at the
// segment boundaries about z (a planar arm). Segment s rotates by angle(k, s) about its start.
// part_of_triangle receives the true segment of every triangle.
inline MeshAnimation jointed_tube(int parts, int frames, std::vector<int>* part_of_triangle = nullptr,
                                  int rings_per_part = 6, int around = 10) {
  MeshAnimation a;
  const double seg_len = 1.0, radius = 0.15;
  const int rings = parts * rings_per_part + 1;
  auto ring_part = [&](int r) { return std::min(parts - 1, r / rings_per_part); };
  for (int r = 0; r < rings; ++r)
    for (int s = 0; s < around; ++s) {
      double th = 2 * M_PI * s / around;
      a.rest.insert(a.rest.end(), {float(r * seg_len / rings_per_part), float(radius * std::cos(th)), float(radius * std::sin(th))});
    }
  for (int r = 0; r + 1 < rings; ++r)
    for (int s = 0; s < around; ++s) {
      uint32_t i0 = uint32_t(r * around + s), i1 = uint32_t(r * around + (s + 1) % around);
      uint32_t j0 = i0 + uint32_t(around), j1 = i1 + uint32_t(around);
      a.triangles.insert(a.triangles.end(), {i0, j0, i1, i1, j0, j1});
      if (part_of_triangle) {
        int p = ring_part(r) == ring_part(r + 1) ? ring_part(r) : -1;  // -1: spans a hinge
        part_of_triangle->insert(part_of_triangle->end(), {p, p});
      }
    }
  // Vertices on a boundary ring belong to the segment that starts there (rigid parts share rings).
  for (int k = 0; k < frames; ++k) {
    // Per segment: cumulative rotation and the joint position.
    std::vector<double> ang(static_cast<size_t>(parts)), jx(ang.size()), jy(ang.size());
    double acc = 0, px = 0, py = 0;
    for (int p = 0; p < parts; ++p) {
      acc += 0.5 * std::sin(0.7 * k + 1.3 * p) + (p == 0 ? 0.2 * k : 0.0);
      ang[size_t(p)] = acc;
      jx[size_t(p)] = px, jy[size_t(p)] = py;
      px += seg_len * std::cos(acc), py += seg_len * std::sin(acc);
    }
    for (int r = 0; r < rings; ++r) {
      int p = ring_part(r);
      for (int s = 0; s < around; ++s) {
        const float* v = &a.rest[3 * size_t(r * around + s)];
        double lx = v[0] - p * seg_len, ly = v[1];
        double c = std::cos(ang[size_t(p)]), sn = std::sin(ang[size_t(p)]);
        a.frames.insert(a.frames.end(), {float(jx[size_t(p)] + c * lx - sn * ly + 0.1 * k), float(jy[size_t(p)] + sn * lx + c * ly), v[2]});
      }
    }
  }
  a.rest_is_separate = true;
  a.name = "jointed_tube";
  return a;
}

}  // namespace ossify::test
