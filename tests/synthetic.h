// Synthetic animations with known structure, built in the tests.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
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

// A flat star-shaped sheet in the xy plane: a square body |x|, |y| <= 0.6 and four arms 0.4 wide
// out to ±2 along x and y, each turning in 3D about a ball joint at the middle of its base
// (±0.6, 0) or (0, ±0.6), while the body itself turns and moves. The cells between body and arms stretch like
// skin. pivots receives the four true joints (x, y, z), arm order +x, −x, +y, −y.
inline MeshAnimation star_sheet(int frames, std::vector<float>* pivots = nullptr) {
  MeshAnimation a;
  const int n = 40;            // grid cells per side over [−2, 2]
  const double h = 4.0 / n, w = 0.6, half = 0.2;
  auto inside = [&](double x, double y) {
    const double ax = std::fabs(x), ay = std::fabs(y);
    return (ax <= w + 1e-9 && ay <= w + 1e-9) || ax <= half + 1e-9 || ay <= half + 1e-9;
  };
  std::vector<int> index((n + 1) * (n + 1), -1);
  for (int r = 0; r <= n; ++r)
    for (int c = 0; c <= n; ++c) {
      const double x = -2 + c * h, y = -2 + r * h;
      if (!inside(x, y)) continue;
      index[size_t(r * (n + 1) + c)] = int(a.rest.size() / 3);
      a.rest.insert(a.rest.end(), {float(x), float(y), 0.0f});
    }
  for (int r = 0; r < n; ++r)
    for (int c = 0; c < n; ++c) {
      const int i00 = index[size_t(r * (n + 1) + c)], i10 = index[size_t(r * (n + 1) + c + 1)];
      const int i01 = index[size_t((r + 1) * (n + 1) + c)], i11 = index[size_t((r + 1) * (n + 1) + c + 1)];
      if (i00 < 0 || i10 < 0 || i01 < 0 || i11 < 0) continue;
      a.triangles.insert(a.triangles.end(), {uint32_t(i00), uint32_t(i10), uint32_t(i11), uint32_t(i00), uint32_t(i11), uint32_t(i01)});
    }
  const double piv[4][3] = {{w, 0, 0}, {-w, 0, 0}, {0, w, 0}, {0, -w, 0}};
  if (pivots)
    for (const auto& p : piv) pivots->insert(pivots->end(), {float(p[0]), float(p[1]), float(p[2])});
  // Rotation of angle t about a unit axis, row-major.
  auto rotation = [](double ax, double ay, double az, double t, double R[9]) {
    const double l = std::sqrt(ax * ax + ay * ay + az * az);
    ax /= l, ay /= l, az /= l;
    const double c = std::cos(t), s = std::sin(t), u = 1 - c;
    const double M[9] = {c + ax * ax * u,      ax * ay * u - az * s, ax * az * u + ay * s,
                         ay * ax * u + az * s, c + ay * ay * u,      ay * az * u - ax * s,
                         az * ax * u - ay * s, az * ay * u + ax * s, c + az * az * u};
    for (int q = 0; q < 9; ++q) R[q] = M[q];
  };
  const size_t V = a.rest.size() / 3;
  for (int k = 0; k < frames; ++k) {
    double Rb[9], tb[3] = {0.05 * k, 0.02 * k, 0.03 * std::sin(0.5 * k)};
    rotation(0.2, 0.3, 1.0, 0.15 * std::sin(0.4 * k), Rb);
    double Ra[4][9];
    for (int arm = 0; arm < 4; ++arm)
      rotation(std::sin(1.7 * arm + 0.3 * k), std::cos(0.9 * arm + 0.5 * k), 0.6 + 0.4 * std::sin(arm + 0.2 * k),
               0.6 * std::sin(0.45 * k + 1.1 * arm), Ra[arm]);
    for (size_t i = 0; i < V; ++i) {
      const double p[3] = {a.rest[3 * i], a.rest[3 * i + 1], a.rest[3 * i + 2]};
      int arm = -1;
      if (p[0] > w + 1e-9) arm = 0;
      else if (p[0] < -w - 1e-9) arm = 1;
      else if (p[1] > w + 1e-9) arm = 2;
      else if (p[1] < -w - 1e-9) arm = 3;
      double q[3] = {p[0], p[1], p[2]};
      if (arm >= 0) {  // about the arm's pivot, in the body's frame
        const double* c = piv[arm];
        const double d[3] = {p[0] - c[0], p[1] - c[1], p[2] - c[2]};
        for (int x = 0; x < 3; ++x) q[x] = c[x] + Ra[arm][3 * x] * d[0] + Ra[arm][3 * x + 1] * d[1] + Ra[arm][3 * x + 2] * d[2];
      }
      for (int x = 0; x < 3; ++x) a.frames.push_back(float(Rb[3 * x] * q[0] + Rb[3 * x + 1] * q[1] + Rb[3 * x + 2] * q[2] + tb[x]));
    }
  }
  a.rest_is_separate = true;
  a.name = "star_sheet";
  return a;
}

inline MeshAnimation cut_along(const MeshAnimation& a, const std::vector<uint32_t>& part, double shrink = 0.03);

// `a` cut into `pieces` separate parts, the way game characters are built from eyes, teeth,
// clothes and armour: k-means (deterministic, `iterations` Lloyd steps from evenly spaced seeds)
// over the rest triangles' centroids, each part given its own copy of its vertices, and every
// part shrunk by `shrink` about its own centroid in the rest pose and in every frame, so that no
// two parts share or touch a position. The parts still move as the original surface does.
// piece_of_triangle receives each triangle's part (T, the input's triangle order is kept).
inline MeshAnimation cut_into_pieces(const MeshAnimation& a, size_t pieces, double shrink = 0.03,
                                     std::vector<uint32_t>* piece_of_triangle = nullptr, int iterations = 10) {
  const size_t T = a.triangle_count();
  pieces = std::max<size_t>(1, std::min(pieces, T));
  std::vector<double> cen(3 * T);
  for (size_t t = 0; t < T; ++t)
    for (int c = 0; c < 3; ++c) {
      double s = 0;
      for (int m = 0; m < 3; ++m) s += a.rest[3 * a.triangles[3 * t + size_t(m)] + size_t(c)];
      cen[3 * t + size_t(c)] = s / 3;
    }
  std::vector<double> seed(3 * pieces);
  for (size_t p = 0; p < pieces; ++p)
    for (int c = 0; c < 3; ++c) seed[3 * p + size_t(c)] = cen[3 * (p * T / pieces) + size_t(c)];
  std::vector<uint32_t> part(T, 0);
  for (int it = 0; it <= iterations; ++it) {
    for (size_t t = 0; t < T; ++t) {
      double best = 1e300;
      for (size_t p = 0; p < pieces; ++p) {
        double d = 0;
        for (int c = 0; c < 3; ++c) d += (cen[3 * t + size_t(c)] - seed[3 * p + size_t(c)]) * (cen[3 * t + size_t(c)] - seed[3 * p + size_t(c)]);
        if (d < best) best = d, part[t] = uint32_t(p);
      }
    }
    std::vector<double> sum(3 * pieces, 0.0), n(pieces, 0.0);
    for (size_t t = 0; t < T; ++t) {
      n[part[t]] += 1;
      for (int c = 0; c < 3; ++c) sum[3 * part[t] + size_t(c)] += cen[3 * t + size_t(c)];
    }
    for (size_t p = 0; p < pieces; ++p)
      if (n[p] > 0)
        for (int c = 0; c < 3; ++c) seed[3 * p + size_t(c)] = sum[3 * p + size_t(c)] / n[p];
  }
  MeshAnimation out = cut_along(a, part, shrink);
  if (piece_of_triangle) *piece_of_triangle = part;
  return out;
}

// `a` cut into the parts `part` names (T, 0-based): each part given its own copy of its vertices
// and shrunk by `shrink` about its own centroid in the rest pose and in every frame.
inline MeshAnimation cut_along(const MeshAnimation& a, const std::vector<uint32_t>& part, double shrink) {
  const size_t T = a.triangle_count(), V = a.vertex_count(), F = a.frame_count();
  const size_t pieces = part.empty() ? 1 : size_t(*std::max_element(part.begin(), part.end())) + 1;
  // One copy of a vertex per part that uses it, in order of first use.
  MeshAnimation out;
  std::vector<uint32_t> source;           // the input vertex of each new vertex
  std::vector<uint32_t> owner;            // its part
  std::vector<int64_t> copy(V * pieces, -1);
  out.triangles.resize(3 * T);
  for (size_t t = 0; t < T; ++t)
    for (int m = 0; m < 3; ++m) {
      const uint32_t v = a.triangles[3 * t + size_t(m)];
      int64_t& c = copy[size_t(v) * pieces + part[t]];
      if (c < 0) c = int64_t(source.size()), source.push_back(v), owner.push_back(part[t]);
      out.triangles[3 * t + size_t(m)] = uint32_t(c);
    }
  const size_t W = source.size();
  auto place = [&](const float* positions, float* into) {
    std::vector<double> mid(3 * pieces, 0.0), n(pieces, 0.0);
    for (size_t i = 0; i < W; ++i) {
      n[owner[i]] += 1;
      for (int c = 0; c < 3; ++c) mid[3 * owner[i] + size_t(c)] += positions[3 * source[i] + size_t(c)];
    }
    for (size_t i = 0; i < W; ++i)
      for (int c = 0; c < 3; ++c) {
        const double m = mid[3 * owner[i] + size_t(c)] / n[owner[i]];
        into[3 * i + size_t(c)] = float(m + (1 - shrink) * (positions[3 * source[i] + size_t(c)] - m));
      }
  };
  out.rest.resize(3 * W);
  place(a.rest.data(), out.rest.data());
  out.frames.resize(3 * W * F);
  for (size_t k = 0; k < F; ++k) place(a.frame(k).data(), &out.frames[3 * W * k]);
  out.fps = a.fps;
  out.rest_is_separate = a.rest_is_separate;
  out.name = a.name + "-pieces";
  return out;
}

// `a` with separate follower pieces, the way eyes, teeth or armour plates sit on a character: a
// copy of each triangle list in `patches` (triangle indices into `a`), its vertices pushed out by
// `offset` along their area-weighted normals in the rest pose and in every frame. A follower
// moves with the surface under it (rigidly where that surface is rigid) but shares no vertex
// with it. The followers' vertices come after `a`'s.
inline MeshAnimation with_followers(const MeshAnimation& a, const std::vector<std::vector<uint32_t>>& patches, double offset) {
  const size_t V = a.vertex_count(), T = a.triangle_count(), F = a.frame_count();
  MeshAnimation out = a;
  std::vector<uint32_t> source;  // the vertex of `a` each follower vertex copies
  for (const auto& patch : patches) {
    std::vector<int64_t> copy(V, -1);
    for (uint32_t t : patch)
      for (int m = 0; m < 3; ++m) {
        const uint32_t v = a.triangles[3 * size_t(t) + size_t(m)];
        if (copy[v] < 0) copy[v] = int64_t(V + source.size()), source.push_back(v);
        out.triangles.push_back(uint32_t(copy[v]));
      }
  }
  auto pushed = [&](const float* p, std::vector<float>& into) {
    std::vector<double> n(3 * V, 0.0);
    for (size_t t = 0; t < T; ++t) {
      const float* x = p + 3 * a.triangles[3 * t];
      const float* y = p + 3 * a.triangles[3 * t + 1];
      const float* z = p + 3 * a.triangles[3 * t + 2];
      const double e1[3] = {double(y[0]) - x[0], double(y[1]) - x[1], double(y[2]) - x[2]};
      const double e2[3] = {double(z[0]) - x[0], double(z[1]) - x[1], double(z[2]) - x[2]};
      const double c[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
      for (int m = 0; m < 3; ++m)
        for (int q = 0; q < 3; ++q) n[3 * a.triangles[3 * t + size_t(m)] + size_t(q)] += c[q];
    }
    for (uint32_t v : source) {
      const double* d = &n[3 * size_t(v)];
      const double l = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
      for (int q = 0; q < 3; ++q) into.push_back(float(p[3 * size_t(v) + size_t(q)] + (l > 0 ? offset * d[q] / l : 0.0)));
    }
  };
  out.rest.clear();
  out.rest.insert(out.rest.end(), a.rest.begin(), a.rest.end());
  pushed(a.rest.data(), out.rest);
  out.frames.clear();
  for (size_t k = 0; k < F; ++k) {
    const auto f = a.frame(k);
    out.frames.insert(out.frames.end(), f.begin(), f.end());
    pushed(f.data(), out.frames);
  }
  out.name = a.name + "-followers";
  return out;
}

}  // namespace ossify::test
