#include "ossify/formats/rig_reconstruction.h"

#include <algorithm>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

#include "ossify/formats/rig_pose.h"

namespace ossify {

void reconstruct_frame(const Rig& rig, size_t k, std::span<float> out) {
  const size_t V = rig.vertex_count(), J = rig.bone_count();
  std::fill(out.begin(), out.end(), 0.0f);
  for (size_t i = 0; i < V; ++i)
    for (size_t s = 0; s < 4; ++s) {
      const float w = rig.skin_weights[4 * i + s];
      if (w == 0) continue;
      const size_t j = rig.skin_bones[4 * i + s];
      const float* q = &rig.rotations[4 * (k * J + j)];
      const float* t = &rig.translations[3 * (k * J + j)];
      float y[3];
      quat_rotate(QuatT<float>{q[0], q[1], q[2], q[3]}, &rig.rest_positions[3 * i], y);
      for (size_t c = 0; c < 3; ++c) out[3 * i + c] += w * (y[c] + t[c]);
    }
}

namespace {

// The metrics of the rig's frames [k_begin, k_end) against the animation's frames from
// k_begin - offset: the frames reconstructed `threads` at a time (0: every core) and added in
// order, so the sums are the one-thread loop's bit for bit. With `limit` >= 0 it stops, returning
// nothing, once the erms is proven above it. The counts are the caller's to check.
std::optional<ErrorMetrics> measure_frames(const Rig& rig, const MeshAnimation& animation, size_t k_begin, size_t k_end,
                                           size_t offset, double limit, int threads) {
  const size_t F = k_end - k_begin, n = rig.rest_positions.size();
  const size_t T = threads > 0 ? size_t(threads) : std::max<size_t>(1, std::thread::hardware_concurrency());
  // Frames reconstructed together: enough to repay starting the threads, at most 32 MiB of them.
  const size_t frames_in_32_mib = std::max<size_t>(1, (size_t(32) << 20) / (sizeof(float) * std::max<size_t>(n, 1)));
  const size_t batch = std::min({std::max<size_t>(F, 1), T > 1 ? 8 * T : size_t(1), std::max(T, frames_in_32_mib)});
  ErrorAccumulator acc(rig.vertex_count(), bounding_box_diagonal(rig.rest_positions));
  std::vector<float> recon(batch * n);
  for (size_t f0 = 0; f0 < F; f0 += batch) {
    const size_t m = std::min(batch, F - f0), k0 = k_begin + f0;
    auto work = [&](size_t t) {
      for (size_t f = t; f < m; f += T) reconstruct_frame(rig, k0 + f, std::span<float>(recon).subspan(f * n, n));
    };
    std::vector<std::thread> pool;
    size_t started = 1;  // thread 0 is this one; a thread the system refuses leaves its frames here
    try {
      for (; started < std::min(T, m); ++started) pool.emplace_back(work, started);
    } catch (const std::system_error&) {
    }
    for (size_t t = started; t < std::min(T, m); ++t) work(t);
    work(0);
    for (std::thread& th : pool) th.join();
    for (size_t f = 0; f < m; ++f) {
      acc.add_frame(animation.frame(k0 + f - offset), std::span<const float>(recon).subspan(f * n, n));
      if (limit >= 0 && acc.erms_lower_bound(F) > limit) return std::nullopt;
    }
  }
  return acc.result();
}

Status same_counts(const Rig& rig, const MeshAnimation& animation) {
  if (rig.vertex_count() != animation.vertex_count())
    return Error{"the rig has " + std::to_string(rig.vertex_count()) + " vertices, the animation " +
                 std::to_string(animation.vertex_count())};
  if (rig.frame_count() != animation.frame_count())
    return Error{"the rig has " + std::to_string(rig.frame_count()) + " frames, the animation " +
                 std::to_string(animation.frame_count())};
  return {};
}

}  // namespace

Result<ErrorMetrics> rig_error(const Rig& rig, const MeshAnimation& animation) {
  if (Status st = same_counts(rig, animation); !st) return Error{st.message()};
  return *measure_frames(rig, animation, 0, rig.frame_count(), 0, -1, 1);
}

Result<std::optional<ErrorMetrics>> rig_error_within(const Rig& rig, const MeshAnimation& animation, double limit, int threads) {
  if (Status st = same_counts(rig, animation); !st) return Error{st.message()};
  return measure_frames(rig, animation, 0, rig.frame_count(), 0, limit, threads);
}

Result<std::vector<ErrorMetrics>> clip_errors(const Rig& rig, const MeshAnimation& animation, size_t first_clip, int threads) {
  if (rig.vertex_count() != animation.vertex_count())
    return Error{"the rig has " + std::to_string(rig.vertex_count()) + " vertices, the animation " +
                 std::to_string(animation.vertex_count())};
  const std::vector<Clip> clips = rig.clip_list();
  if (first_clip >= clips.size()) return Error{"the rig has no clip " + std::to_string(first_clip)};
  const size_t offset = clips[first_clip].first_frame;
  if (rig.frame_count() - offset != animation.frame_count())
    return Error{"the rig's clips from " + std::to_string(first_clip) + " have " + std::to_string(rig.frame_count() - offset) +
                 " frames, the animation " + std::to_string(animation.frame_count())};
  std::vector<ErrorMetrics> out;
  for (size_t c = first_clip; c < clips.size(); ++c)
    out.push_back(*measure_frames(rig, animation, clips[c].first_frame, clips[c].first_frame + clips[c].frame_count, offset, -1,
                                  threads));
  return out;
}

}  // namespace ossify
