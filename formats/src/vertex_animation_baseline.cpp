#include "ossify/formats/vertex_animation_baseline.h"

#include <meshoptimizer.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "entropy_stage.h"
#include "ossify/formats/metrics.h"

namespace ossify {
namespace {

// The baseline's streams are the largest anything here compresses (1.4 MB on horse-gallop), so
// its stage runs at the writer's search level; docs/rig_file.md compares it with level 19.
constexpr int kBaselineZstdLevel = detail::kSearchZstdLevel;

// Appends the vertex codec's output to `stream` and returns its size.
size_t vertex_codec_bytes(const void* data, size_t count, size_t element_size, std::vector<uint8_t>& scratch,
                          std::vector<uint8_t>& stream) {
  meshopt_encodeVertexVersion(0);
  scratch.resize(meshopt_encodeVertexBufferBound(count, element_size));
  const size_t n = meshopt_encodeVertexBuffer(scratch.data(), scratch.size(), data, count, element_size);
  stream.insert(stream.end(), scratch.begin(), scratch.begin() + std::ptrdiff_t(n));
  return n;
}

}  // namespace

Result<BaselineReport> vertex_animation_baseline(const MeshAnimation& a, int bits) {
  const size_t V = a.vertex_count(), F = a.frame_count();
  if (V == 0 || F == 0 || a.triangles.empty()) return Error{"the baseline needs vertices, triangles and frames"};
  if (bits < 1 || bits > 16) return Error{"baseline bits must be in 1..16"};
  BaselineReport r;
  r.bits = bits;

  std::vector<uint32_t> tris(a.triangles.size());
  meshopt_optimizeVertexCache(tris.data(), a.triangles.data(), tris.size(), V);
  meshopt_encodeIndexVersion(1);
  std::vector<uint8_t> scratch(meshopt_encodeIndexBufferBound(tris.size(), V));
  r.triangle_bytes = meshopt_encodeIndexBuffer(scratch.data(), scratch.size(), tris.data(), tris.size());
  const size_t triangles_staged =
      std::min(r.triangle_bytes, detail::zstd_pack(std::span(scratch.data(), r.triangle_bytes), kBaselineZstdLevel).size());

  float lo[3], hi[3];
  for (int c = 0; c < 3; ++c) lo[c] = std::numeric_limits<float>::max(), hi[c] = -lo[c];
  for (size_t n = 0; n < a.frames.size(); ++n) lo[n % 3] = std::min(lo[n % 3], a.frames[n]), hi[n % 3] = std::max(hi[n % 3], a.frames[n]);
  double extent = 0;
  for (int c = 0; c < 3; ++c) extent = std::max(extent, double(hi[c]) - lo[c]);
  const double levels = double((1u << bits) - 1);
  const double step = extent > 0 ? extent / levels : 1.0;

  ErrorAccumulator acc(V, bounding_box_diagonal(a.rest));
  std::vector<uint16_t> q(4 * V, 0), prev(4 * V, 0), delta(4 * V, 0);
  std::vector<float> recon(3 * V);
  r.frame_by_frame_bytes = r.delta_bytes = r.triangle_bytes;
  std::vector<uint8_t> frame_by_frame, deltas;  // every frame's codec output, for the entropy stage
  for (size_t k = 0; k < F; ++k) {
    const auto f = a.frame(k);
    for (size_t i = 0; i < V; ++i)
      for (size_t c = 0; c < 3; ++c) {
        const double v = std::clamp(std::round((double(f[3 * i + c]) - lo[c]) / step), 0.0, levels);
        q[4 * i + c] = uint16_t(v);
        recon[3 * i + c] = float(lo[c] + v * step);
        // The difference modulo 2^16 (decodable by adding back), zigzagged so that small
        // differences of either sign have small codes.
        const int16_t d = int16_t(uint16_t(q[4 * i + c] - prev[4 * i + c]));
        delta[4 * i + c] = uint16_t((uint16_t(d) << 1) ^ uint16_t(d >> 15));
      }
    acc.add_frame(f, recon);
    r.frame_by_frame_bytes += vertex_codec_bytes(q.data(), V, 8, scratch, frame_by_frame);
    r.delta_bytes += vertex_codec_bytes(k == 0 ? q.data() : delta.data(), V, 8, scratch, deltas);
    prev.swap(q);
  }
  r.bytes = std::min(r.frame_by_frame_bytes, r.delta_bytes);
  r.ratio = size_metrics(r.bytes, F, V, a.triangle_count()).ratio;
  // The rig file's entropy stage on the same streams: one zstd frame over each layout's frames.
  auto staged = [&](const std::vector<uint8_t>& stream) {
    const size_t z = detail::zstd_pack(stream, kBaselineZstdLevel).size();
    return triangles_staged + (z > 0 ? std::min(z, stream.size()) : stream.size());
  };
  r.entropy_stage_bytes = std::min(staged(frame_by_frame), staged(deltas));
  r.entropy_stage_ratio = size_metrics(r.entropy_stage_bytes, F, V, a.triangle_count()).ratio;
  r.erms = acc.result().erms;
  return r;
}

}  // namespace ossify
