#include <chrono>
#include <thread>

#include "commands.h"
#include "json_writer.h"
#include "ossify/encoder/encode.h"
#include "progress_bar.h"

namespace ossify::cli {

int run_encode(int argc, char** argv) {
  std::set<std::string> values = kInputOptions;
  values.insert({"--bones", "--tolerance", "--max-influences", "--refine", "--threads", "--stop-after"});
  auto args = parse_or_report("encode", argc, argv, values, {"--weld", "--no-locality"});
  if (!args) return 2;
  if (args->positional().size() != 1) {
    std::fprintf(stderr, "ossify encode: expected one INPUT\n");
    return 2;
  }
  if (args->has("--bones") && args->has("--tolerance")) {
    std::fprintf(stderr, "ossify encode: give --bones or --tolerance, not both\n");
    return 2;
  }
  const std::string input = args->positional()[0];
  encoder::EncodeOptions eo;
  eo.bones = int(args->integer("--bones", 0, 1, 65535));
  eo.tolerance = args->number("--tolerance", -1, 1e-9, 1e9);
  eo.max_influences = int(args->integer("--max-influences", 4, 1, 4));
  eo.refine_iterations = int(args->integer("--refine", 40, 0, 10000));
  eo.threads = int(args->integer("--threads", 0, 0, 256));
  eo.enforce_locality = !args->has("--no-locality");
  const std::string stop = args->get("--stop-after");
  if (!stop.empty() && stop != "clustering") {
    std::fprintf(stderr, "ossify encode: --stop-after takes 'clustering'\n");
    return 2;
  }
  eo.stop_after_clustering = stop == "clustering";
  ProgressBar bar(args->has("--quiet"));
  auto progress = [&](std::string_view s, double f) { return bar.update(s, f); };
  auto t0 = std::chrono::steady_clock::now();
  auto anim = load_mesh_animation(input, load_options(*args), progress);
  const double load_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!anim) return fail("encode", anim.message());
  auto result = encoder::encode(*anim, eo, progress);
  bar.finish();
  if (!result) return fail("encode", input + ": " + result.message());
  const Rig& rig = result->rig;
  const ErrorMetrics& m = result->metrics;
  const int threads = eo.threads > 0 ? eo.threads : int(std::max(1u, std::thread::hardware_concurrency()));
  if (args->has("--json")) {
    JsonWriter j;
    j.begin_object()
        .field("input", input)
        .field("bones", rig.bone_count())
        .field("frames", anim->frame_count())
        .field("vertices", anim->vertex_count())
        .field("triangles", anim->triangle_count())
        .field("rms", m.rms)
        .field("erms", m.erms)
        .field("kg", m.kg)
        .field("max_err", m.max_err)
        .field("erms_paper", result->paper_erms)
        .field("erms_before_locality", result->erms_before_locality)
        .field("refine_iterations", result->refine.iterations)
        .field("root", size_t(0));
    j.key("parents").begin_array();
    for (int32_t p : rig.parents) j.value(int(p));
    j.end_array();
    j.key("time_s").begin_object()
        .field("load", load_s)
        .field("clustering", result->time.clustering)
        .field("skinning", result->time.skinning)
        .field("refine", result->time.refine)
        .field("skeleton", result->time.skeleton)
        .field("total", load_s + result->time.total)
        .end_object();
    j.field("threads", threads);
    if (!result->tolerance_search.empty()) {
      j.key("tolerance_search").begin_array();
      for (auto [n, e] : result->tolerance_search) j.begin_object().field("bones", n).field("erms", e).end_object();
      j.end_array();
    }
    j.end_object();
    std::printf("%s\n", j.str().c_str());
  } else {
    std::printf("%s: %zu bones, erms %.4f (paper pipeline %.4f), kg %.4f, rms %.6g, max_err %.6g\n", input.c_str(),
                rig.bone_count(), m.erms, result->paper_erms, m.kg, m.rms, m.max_err);
    std::printf("  time: load %.3f s, clustering %.3f s, skinning %.3f s, refine %.3f s (%d iterations), skeleton %.4f s\n",
                load_s, result->time.clustering, result->time.skinning, result->time.refine, result->refine.iterations,
                result->time.skeleton);
  }
  return 0;
}

}  // namespace ossify::cli
