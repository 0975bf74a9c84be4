// ossify eval OUT.oss INPUT: plays the rig back through the runtime (GPU by default, CPU fast path
// otherwise) and measures it against the input animation, beside the vertex-animation baseline.
#include <chrono>
#include <memory>
#include <thread>

#include "commands.h"
#include "json_writer.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/metrics.h"
#include "ossify/formats/rig_file.h"
#include "ossify/formats/vertex_animation_baseline.h"
#include "ossify/runtime/fast_skinning_job.h"
#include "ossify/runtime/gpu_context.h"
#include "ossify/runtime/gpu_skinner.h"
#include "ossify/runtime/player.h"
#include "progress_bar.h"

namespace ossify::cli {

int run_eval(int argc, char** argv) {
  auto args = parse_or_report("eval", argc, argv);
  if (!args) return 2;
  if (args->positional().size() < 2) {
    std::fprintf(stderr, "ossify eval: expected OUT.oss INPUT (or one INPUT per clip)\n");
    return 2;
  }
  if (args->has("--gpu") && args->has("--cpu")) {
    std::fprintf(stderr, "ossify eval: give --gpu or --cpu, not both\n");
    return 2;
  }
  const std::string rig_path = args->positional()[0], input = args->positional()[1];  // the first input
  const int threads = int(args->integer("--threads", 0, 0, 256));
  runtime::GpuContextOptions gpu_options;
  gpu_options.platform = args->get("--egl-platform").empty() ? "auto" : args->get("--egl-platform");

  auto t0 = std::chrono::steady_clock::now();
  auto file = read_file(rig_path);
  if (!file) return fail("eval", file.message());
  const std::span<const uint8_t> bytes(reinterpret_cast<const uint8_t*>(file->data()), file->size());
  auto rig = load_rig(bytes);
  if (!rig) return fail("eval", rig_path + ": " + rig.message());
  ProgressBar bar(args->has("--quiet"));
  // One input per clip, matched by order (or a glTF's --clip list): all of them together must
  // hold the rig's frames.
  const std::vector<std::string> inputs(args->positional().begin() + 1, args->positional().end());
  auto anim = load_clips(inputs, load_options(*args), args->get_all("--clip"),
                         [&](std::string_view s, double f) { return bar.update(s, f); });
  bar.finish();
  if (!anim) return fail("eval", anim.message());
  const double load_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (anim->vertex_count() != rig->vertex_count())
    return fail("eval", rig_path + " has " + std::to_string(rig->vertex_count()) + " vertices but " + input + " has " +
                            std::to_string(anim->vertex_count()));
  if (anim->frame_count() != rig->frame_count())
    return fail("eval", rig_path + " has " + std::to_string(rig->frame_count()) + " frames but " + input + " has " +
                            std::to_string(anim->frame_count()));

  const size_t V = rig->vertex_count(), J = rig->bone_count(), F = rig->frame_count();
  std::vector<uint16_t> unorm(4 * V);
  runtime::weights_to_unorm16(rig->skin_weights, unorm);
  const std::vector<Clip> clips = rig->clip_list();
  if (!anim->clips.empty() && anim->clips.size() != clips.size())
    return fail("eval", rig_path + " has " + std::to_string(clips.size()) + " clips but the input has " +
                            std::to_string(anim->clips.size()));
  std::vector<runtime::Matrix3x4> palette(J);
  std::vector<float> out(3 * V);

  // The backend: the GPU unless --cpu; without --gpu a missing GPU falls back to the CPU.
  std::unique_ptr<runtime::GpuContext> gpu;
  std::string backend;
  if (!args->has("--cpu")) {
    auto ctx = runtime::GpuContext::create(gpu_options);
    if (ctx) {
      gpu = std::move(*ctx);
      backend = "gpu: " + gpu->renderer();
    } else if (args->has("--gpu")) {
      return fail("eval", "--gpu: " + ctx.message());
    } else {
      std::fprintf(stderr, "ossify eval: no GPU (%s); skinning on the CPU\n", ctx.message().c_str());
    }
  }
  std::optional<runtime::GpuSkinner> skinner;
  if (gpu) {
    auto s = runtime::GpuSkinner::create(*gpu, rig->rest_positions, rig->skin_bones, unorm, J);
    if (!s) return fail("eval", s.message());
    skinner.emplace(std::move(*s));
  }
  const int cpu_threads = threads > 0 ? threads : int(std::max(1u, std::thread::hardware_concurrency()));
  runtime::WorkerPool pool(gpu ? 1 : cpu_threads);
  std::vector<float> scratch(runtime::fast_skinning_scratch_floats(J));
  // Built once: with more than 32 bones the job then skins each run of vertices from a 32-bone table.
  const runtime::SkinPartition partition = gpu ? runtime::SkinPartition{} : runtime::partition_skin(rig->skin_bones, unorm, J);
  if (!gpu) {
    runtime::FastSkinningJob probe{palette, rig->rest_positions, rig->skin_bones, unorm, out, scratch, &pool};
    probe.partition = &partition;
    backend = std::string("cpu: ") + runtime::FastSkinningJob::KernelName(probe.isa, J, probe.UsesPartition()) + ", " +
              std::to_string(pool.threads()) + " threads";
  }

  ErrorAccumulator acc(V, bounding_box_diagonal(rig->rest_positions));
  std::vector<ErrorAccumulator> clip_acc(clips.size(), ErrorAccumulator(V, bounding_box_diagonal(rig->rest_positions)));
  double skin_s = 0;
  for (size_t c = 0; c < clips.size(); ++c) {
    runtime::Player player(*rig, c);
    for (size_t k = clips[c].first_frame; k < clips[c].first_frame + clips[c].frame_count; ++k) {
      auto ts = std::chrono::steady_clock::now();
      player.sample(double(k - clips[c].first_frame) / double(clips[c].fps), runtime::PlaybackMode::kClamp, palette);
      if (skinner) {
        if (Status st = skinner->skin(palette, out); !st) return fail("eval", st.message());
      } else {
        runtime::FastSkinningJob job{palette, rig->rest_positions, rig->skin_bones, unorm, out, scratch, &pool};
        job.partition = &partition;
        if (!job.Run()) return fail("eval", rig_path + ": the skin does not fit the skinning job");
      }
      skin_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - ts).count();
      acc.add_frame(anim->frame(k), out);
      clip_acc[c].add_frame(anim->frame(k), out);
    }
  }
  const ErrorMetrics m = acc.result();
  const SizeMetrics size = size_metrics(bytes.size(), F, V, anim->triangle_count());
  auto baseline = vertex_animation_baseline(*anim);
  if (!baseline) return fail("eval", input + ": " + baseline.message());

  if (args->has("--json")) {
    JsonWriter j;
    j.begin_object()
        .field("rig", rig_path)
        .field("input", input)
        .field("backend", backend)
        .field("frames", F)
        .field("vertices", V)
        .field("bones", J)
        .field("rms", m.rms)
        .field("erms", m.erms)
        .field("kg", m.kg)
        .field("max_err", m.max_err)
        .field("file_bytes", size.file_bytes)
        .field("raw_bytes", size.raw_bytes)
        .field("ratio", size.ratio)
        .field("bpvf", size.bpvf);
    j.key("baseline").begin_object()
        .field("bytes", baseline->bytes)
        .field("ratio", baseline->ratio)
        .field("erms", baseline->erms)
        .field("bits", baseline->bits)
        .field("entropy_stage_bytes", baseline->entropy_stage_bytes)
        .field("entropy_stage_ratio", baseline->entropy_stage_ratio)
        .end_object();
    j.key("clips").begin_array();
    for (size_t c = 0; c < clips.size(); ++c) {
      const ErrorMetrics e = clip_acc[c].result();
      j.begin_object().field("name", clips[c].name).field("frames", clips[c].frame_count).field("fps", double(clips[c].fps));
      j.field("erms", e.erms).field("kg", e.kg).field("max_err", e.max_err).end_object();
    }
    j.end_array();
    j.key("time_s").begin_object().field("load", load_s).field("skin", skin_s).field("per_frame", skin_s / double(F)).end_object();
    j.end_object();
    std::printf("%s\n", j.str().c_str());
  } else {
    std::printf("%s on %s (%s): erms %.4f, kg %.4f, rms %.6g, max_err %.6g over %zu frames\n", rig_path.c_str(),
                input.c_str(), backend.c_str(), m.erms, m.kg, m.rms, m.max_err, F);
    std::printf("  %zu bytes, ratio %.1f:1, %.3f bpvf; 16-bit vertex animation: %zu bytes, %.2f:1, erms %.4f (the rig is %.1fx smaller);"
                " through zstd: %zu bytes, %.2f:1 (%.1fx)\n",
                size.file_bytes, size.ratio, size.bpvf, baseline->bytes, baseline->ratio, baseline->erms,
                double(baseline->bytes) / double(size.file_bytes), baseline->entropy_stage_bytes, baseline->entropy_stage_ratio,
                double(baseline->entropy_stage_bytes) / double(size.file_bytes));
    if (clips.size() > 1)
      for (size_t c = 0; c < clips.size(); ++c) {
        const ErrorMetrics e = clip_acc[c].result();
        std::printf("  clip %s: %zu frames, erms %.4f, max_err %.6g\n", clips[c].name.c_str(), clips[c].frame_count, e.erms,
                    e.max_err);
      }
  }
  return 0;
}

}  // namespace ossify::cli
