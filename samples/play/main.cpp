// play RIG.oss: loads a rig, samples every frame, skins it on the GPU (or on the CPU fast path when
// there is no GL 4.3), and prints per-frame timings. What a game does each frame, and nothing else.
#include <chrono>
#include <cstdio>
#include <optional>
#include <vector>

#include "ossify/formats/rig_file.h"
#include "ossify/runtime/fast_skinning_job.h"
#include "ossify/runtime/gpu_skinner.h"
#include "ossify/runtime/player.h"

using Clock = std::chrono::steady_clock;
static double us_since(Clock::time_point t) { return std::chrono::duration<double, std::micro>(Clock::now() - t).count(); }

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: play RIG.oss\n");
    return 2;
  }
  auto t0 = Clock::now();
  auto rig = ossify::read_rig_file(argv[1]);
  if (!rig) {
    std::fprintf(stderr, "play: %s\n", rig.message().c_str());
    return 1;
  }
  const double load_us = us_since(t0);
  const size_t V = rig->vertex_count(), J = rig->bone_count();
  std::vector<uint16_t> weights(4 * V);
  ossify::runtime::weights_to_unorm16(rig->skin_weights, weights);

  auto ctx = ossify::runtime::GpuContext::create();
  std::optional<ossify::runtime::GpuSkinner> gpu;
  if (ctx) {
    auto s = ossify::runtime::GpuSkinner::create(**ctx, rig->rest_positions, rig->skin_bones, weights, J);
    if (s) gpu.emplace(std::move(*s));
    else std::fprintf(stderr, "play: %s; skinning on the CPU\n", s.message().c_str());
  } else {
    std::fprintf(stderr, "play: %s; skinning on the CPU\n", ctx.message().c_str());
  }
  std::printf("%s: %zu bones, %zu frames, %zu vertices, loaded in %.0f us, skinning on %s\n", argv[1], J,
              rig->frame_count(), V, load_us, gpu ? (*ctx)->renderer().c_str() : "the CPU");

  ossify::runtime::Player player(*rig);
  std::vector<ossify::runtime::Matrix3x4> palette(J);
  std::vector<float> out(3 * V), scratch(ossify::runtime::fast_skinning_scratch_floats(J));
  ossify::runtime::WorkerPool pool(2);
  double total_sample = 0, total_skin = 0;
  for (size_t k = 0; k < rig->frame_count(); ++k) {
    auto ts = Clock::now();
    player.sample(double(k) / rig->fps, ossify::runtime::PlaybackMode::kLoop, palette);
    const double sample_us = us_since(ts);
    ts = Clock::now();
    bool ok = gpu ? bool(gpu->skin(palette, out))
                  : ossify::runtime::FastSkinningJob{palette, rig->rest_positions, rig->skin_bones, weights, out, scratch, &pool}.Run();
    const double skin_us = us_since(ts);
    if (!ok) {
      std::fprintf(stderr, "play: skinning frame %zu failed\n", k);
      return 1;
    }
    total_sample += sample_us, total_skin += skin_us;
    std::printf("frame %3zu: sample %7.2f us, skin %8.1f us, vertex 0 at (%.4f, %.4f, %.4f)\n", k, sample_us, skin_us, out[0], out[1],
                out[2]);
  }
  const double n = double(rig->frame_count());
  std::printf("mean: sample %.2f us, skin %.1f us per frame\n", total_sample / n, total_skin / n);
  return 0;
}
