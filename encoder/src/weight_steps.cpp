#include "weight_steps.h"

#include <algorithm>

#include "parallel.h"
#include "transform_math.h"

namespace ossify::encoder::detail {

std::vector<double> vertex_squared_errors(const MeshAnimation& a, const SkinWeights& skin, const std::vector<RigidTransform>& tr,
                                          size_t J, int threads) {
  const size_t V = a.vertex_count(), F = a.frame_count();
  std::vector<double> R(9 * F * J);
  for (size_t n = 0; n < F * J; ++n) rotation_matrix(tr[n], &R[9 * n]);
  std::vector<double> out(V, 0.0);
  parallel_for(V, threads, [&](size_t b, size_t e) {
    for (size_t i = b; i < e; ++i) {
      double sum = 0;
      for (size_t k = 0; k < F; ++k) {
        const float* f = &a.frame(k)[3 * i];
        double p[3] = {0, 0, 0};
        for (int s = 0; s < 4; ++s) {
          const double w = skin.weights[4 * i + size_t(s)];
          if (w == 0) continue;
          const size_t j = skin.bones[4 * i + size_t(s)];
          double y[3];
          apply(&R[9 * (k * J + j)], tr[k * J + j], &a.rest[3 * i], y);
          for (int c = 0; c < 3; ++c) p[c] += w * y[c];
        }
        for (int c = 0; c < 3; ++c) sum += (p[c] - f[c]) * (p[c] - f[c]);
      }
      out[i] = sum;
    }
  }, 256);
  return out;
}

namespace {

bool carries(const SkinWeights& s, size_t i, uint32_t j) {
  for (size_t x = 4 * i; x < 4 * i + 4; ++x)
    if (s.weights[x] > 0 && s.bones[x] == j) return true;
  return false;
}

}  // namespace

size_t merge_weight_steps(const MeshAnimation& a, const std::vector<uint32_t>& labels, size_t J, const MeshEdges& edges,
                          const std::vector<RigidTransform>& tr, const SkinWeights& old, const SkinWeights& fresh,
                          SkinWeights& out, int threads, int max_passes) {
  const size_t V = a.vertex_count(), T = a.triangle_count();
  out = old;
  const std::vector<double> e_old = vertex_squared_errors(a, old, tr, J, threads);
  const std::vector<double> e_new = vertex_squared_errors(a, fresh, tr, J, threads);
  std::vector<char> take(V, 0);
  size_t taken = 0;
  for (size_t i = 0; i < V; ++i) taken += (take[i] = e_new[i] < e_old[i]);
  if (taken == 0) return 0;
  // The rule's seeds: the vertices of each bone's triangles. A vertex on no triangle is outside it.
  std::vector<std::vector<uint32_t>> seeds(J);
  std::vector<char> on_triangle(V, 0);
  for (size_t f = 0; f < T; ++f)
    for (int m = 0; m < 3; ++m) {
      const uint32_t v = a.triangles[3 * f + size_t(m)];
      seeds[labels[f]].push_back(v);
      on_triangle[v] = 1;
    }
  auto skin_of = [&](size_t i) -> const SkinWeights& { return take[i] ? fresh : old; };
  std::vector<uint32_t> reached(V, 0), queue;
  std::vector<char> back(V);
  uint32_t stamp = 0;
  std::vector<std::vector<uint32_t>> carriers(J);
  for (int pass = 0; pass < max_passes; ++pass) {
    for (auto& c : carriers) c.clear();
    for (size_t i = 0; i < V; ++i)
      if (on_triangle[i]) {
        const SkinWeights& s = skin_of(i);
        for (size_t x = 4 * i; x < 4 * i + 4; ++x)
          if (s.weights[x] > 0) carriers[s.bones[x]].push_back(uint32_t(i));
      }
    std::fill(back.begin(), back.end(), 0);
    bool any = false;
    for (uint32_t j = 0; j < J; ++j) {
      // Bone j's valid carriers: those joined to its seeds through carriers.
      ++stamp;
      queue.clear();
      for (uint32_t v : seeds[j])
        if (reached[v] != stamp && carries(skin_of(v), v, j)) reached[v] = stamp, queue.push_back(v);
      for (size_t h = 0; h < queue.size(); ++h)
        for (uint32_t n = edges.begin[queue[h]]; n < edges.begin[queue[h] + 1]; ++n) {
          const uint32_t v = edges.neighbours[n];
          if (reached[v] != stamp && carries(skin_of(v), v, j)) reached[v] = stamp, queue.push_back(v);
        }
      for (uint32_t i : carriers[j]) {
        if (reached[i] == stamp) continue;
        if (take[i]) {
          back[i] = 1, any = true;
        } else {
          for (uint32_t n = edges.begin[i]; n < edges.begin[i + 1]; ++n) {
            const uint32_t v = edges.neighbours[n];
            if (take[v] && carries(old, v, j)) back[v] = 1, any = true;
          }
        }
      }
    }
    if (!any) {
      size_t kept = 0;
      for (size_t i = 0; i < V; ++i)
        if (take[i]) {
          ++kept;
          std::copy(&fresh.bones[4 * i], &fresh.bones[4 * i] + 4, &out.bones[4 * i]);
          std::copy(&fresh.weights[4 * i], &fresh.weights[4 * i] + 4, &out.weights[4 * i]);
        }
      return kept;
    }
    for (size_t i = 0; i < V; ++i)
      if (back[i]) take[i] = 0;
  }
  return 0;
}

SkinWeights extrapolate_weights(const SkinWeights& now, const SkinWeights& old, double factor, double floor_fraction) {
  SkinWeights out = now;
  const size_t V = now.bones.size() / 4;
  for (size_t i = 0; i < V; ++i) {
    double step[4] = {0, 0, 0, 0};
    int n_now = 0, n_old = 0, matched = 0;
    for (size_t s = 0; s < 4; ++s) {
      n_old += old.weights[4 * i + s] > 0;
      const double w = now.weights[4 * i + s];
      if (!(w > 0)) continue;
      ++n_now;
      for (size_t q = 0; q < 4; ++q)
        if (old.weights[4 * i + q] > 0 && old.bones[4 * i + q] == now.bones[4 * i + s]) {
          step[s] = w - old.weights[4 * i + q], ++matched;
          break;
        }
    }
    if (n_now < 2 || n_now != n_old || matched != n_now) continue;
    double f = factor;
    for (size_t s = 0; s < 4; ++s) {
      const double w = now.weights[4 * i + s];
      if (w > 0 && step[s] < 0) f = std::min(f, (1 - floor_fraction) * w / -step[s]);
    }
    double sum = 0;
    for (size_t s = 0; s < 4; ++s)
      if (now.weights[4 * i + s] > 0) sum += (out.weights[4 * i + s] = now.weights[4 * i + s] + f * step[s]);
    for (size_t s = 0; s < 4; ++s) out.weights[4 * i + s] /= sum;
  }
  return out;
}

}  // namespace ossify::encoder::detail
