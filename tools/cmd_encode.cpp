#include <chrono>
#include <thread>

#include "commands.h"
#include "json_writer.h"
#include "ossify/encoder/encode.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/rig_file.h"
#include "ossify/formats/rig_reconstruction.h"
#include "ossify/formats/vertex_animation_baseline.h"
#include "progress_bar.h"

namespace ossify::cli {

int run_encode(int argc, char** argv) {
  auto args = parse_or_report("encode", argc, argv);
  if (!args) return 2;
  if (args->positional().empty()) {
    std::fprintf(stderr, "ossify encode: expected an INPUT (or several, one clip each)\n");
    return 2;
  }
  if (args->has("--bones") && args->has("--tolerance")) {
    std::fprintf(stderr, "ossify encode: give --bones or --tolerance, not both\n");
    return 2;
  }
  const std::string input = args->positional()[0];
  encoder::EncodeOptions eo;
  // The effort preset first; a research switch given as well overrides its part of the preset.
  const auto effort = encoder::effort_from_name(args->get("--effort", "default"));
  if (!effort) {
    std::fprintf(stderr, "ossify encode: --effort takes fast, default or best, got '%s'\n", args->get("--effort").c_str());
    return 2;
  }
  eo = encoder::with_effort(eo, *effort);
  eo.bones = int(args->integer("--bones", 0, 1, 65535));
  eo.tolerance = args->number("--tolerance", -1, 1e-9, 1e9);
  eo.max_influences = int(args->integer("--max-influences", 4, 1, 4));
  eo.refine_iterations = int(args->integer("--refine", eo.refine_iterations, 0, 10000));
  eo.threads = int(args->integer("--threads", 0, 0, 256));
  eo.enforce_locality = !args->has("--no-locality");
  eo.thorough_refine = eo.thorough_refine || args->has("--thorough");
  eo.reseed_rounds = int(args->integer("--reseed", eo.reseed_rounds, 0, 1000));
  eo.support_steps = int(args->integer("--support-steps", eo.support_steps, 0, 100));
  eo.polish_iterations = int(args->integer("--polish", eo.polish_iterations, 0, 10000));
  eo.polish_growth = !args->has("--polish-keep-bones");
  eo.polish_extrapolate = !args->has("--polish-plain");
  eo.restart_idle_bones = !args->has("--keep-idle-bones");
  eo.finish_once = eo.finish_once || args->has("--finish-once");
  eo.extrapolate = eo.extrapolate || args->has("--extrapolate");
  eo.merge_failed_steps = eo.merge_failed_steps || args->has("--merge-failed-steps");
  eo.attach_joints = args->has("--attach-joints");
  eo.skeleton.joint_regularization =
      args->number("--joint-regularization", eo.skeleton.joint_regularization, 0.0, 1e6);
  const std::string stop = args->get("--stop-after");
  if (!stop.empty() && stop != "clustering") {
    std::fprintf(stderr, "ossify encode: --stop-after takes 'clustering'\n");
    return 2;
  }
  eo.stop_after_clustering = stop == "clustering";
  const std::string output = args->get("-o");
  if (!output.empty()) {
    std::string ext = output.size() >= 4 ? output.substr(output.size() - 4) : "";
    for (char& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
    if (ext != ".oss") {
      std::fprintf(stderr, "ossify encode: -o names the rig file and must end in .oss, got '%s'\n", output.c_str());
      return 2;
    }
  }
  RigQuantization quant;
  quant.lossless = args->has("--lossless");
  quant.position_tolerance = args->number("--position-tolerance", quant.position_tolerance, 1e-9, 1.0);
  quant.translation_tolerance = args->number("--translation-tolerance", quant.translation_tolerance, 1e-9, 1.0);
  quant.rotation_bits = int(args->integer("--rotation-bits", quant.rotation_bits, 4, 16));
  quant.weight_bits = int(args->integer("--weight-bits", quant.weight_bits, 1, 16));
  const double budget = args->number("--quant-budget", 0.02, 0.0, 10.0);
  // Explicit settings are the start of a halving search; without them, the ladder from its
  // coarsest level gives the smallest file within the budget.
  const bool custom_quant = args->has("--position-tolerance") || args->has("--translation-tolerance") ||
                            args->has("--rotation-bits") || args->has("--weight-bits");
  ProgressBar bar(args->has("--quiet"));
  auto progress = [&](std::string_view s, double f) { return bar.update(s, f); };
  auto t0 = std::chrono::steady_clock::now();
  auto anim = load_clips(args->positional(), load_options(*args), args->get_all("--clip"), progress);
  const double load_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!anim) return fail("encode", anim.message());
  auto result = encoder::encode(*anim, eo, progress);
  bar.finish();
  if (!result) {
    // The encoder names the animation; the path says the same, once.
    std::string message = result.message();
    if (message.rfind(anim->name + ": ", 0) == 0) message.erase(0, anim->name.size() + 2);
    return fail("encode", input + ": " + message);
  }
  const Rig& rig = result->rig;
  // Without --bones the search looks for the fewest bones meeting the tolerance; say so when even
  // the most it tries does not (the rig is still the closest it found).
  const bool searched = result->tolerance > 0;
  const double tolerance = result->tolerance;
  const bool tolerance_met = !searched || result->metrics.erms <= tolerance;
  if (!tolerance_met)
    std::fprintf(stderr, "ossify encode: %s: erms %.4f at %zu bones, the most the search tries, is above the tolerance %g%s\n",
                 input.c_str(), result->metrics.erms, rig.bone_count(), tolerance,
                 rig.bone_count() < rig.triangle_count() ? "; --bones N allows more" : " (one bone per triangle)");
  // A refinement that ended hardly below the clustering's error is what a locked fit looks like
  // (no vertex may take a bone it needs): say so, with why the refinement stopped. Rigs already
  // at the input's own precision have nothing left to gain and are not flagged.
  if (eo.refine_iterations > 0 && result->paper_erms > encoder::kNegligibleErms && result->metrics.erms > 0.9 * result->paper_erms)
    std::fprintf(stderr,
                 "ossify encode: %s: the refined rig (erms %.4f) is hardly better than its clustering (erms %.4f); the "
                 "refinement stopped after %d iterations (%s)%s\n",
                 input.c_str(), result->metrics.erms, result->paper_erms, result->refine.iterations,
                 encoder::refine_stop_name(result->refine.stop), eo.enforce_locality ? "; compare --no-locality" : "");
  // The figures a user gets are those of the stored file: encode, reload, measure.
  ErrorMetrics m = result->metrics;
  SizeMetrics size;
  BaselineReport baseline;
  double write_s = 0;
  int tightenings = 0, quant_level = -1;
  std::vector<RigSectionSize> sections;
  Rig stored_rig;  // the written file, loaded back, for the per-clip figures
  if (!output.empty()) {
    auto tw = std::chrono::steady_clock::now();
    Result<BudgetedRigFile> file = Error{"unset"};
    if (quant.lossless || custom_quant) {
      file = encode_rig_file_within_budget(rig, *anim, budget, quant);
    } else {
      // --effort best searches the file once per track layout too (rig_file.h).
      auto ladder = encode_rig_file_smallest_within_budget(rig, *anim, budget, *effort == encoder::Effort::kBest, eo.threads);
      if (ladder) quant_level = ladder->level, file = static_cast<BudgetedRigFile>(*ladder);
      else file = ladder.error();
    }
    if (!file) return fail("encode", output + ": " + file.message());
    if (Status st = write_file_atomic(output, file->bytes); !st) return fail("encode", st.message());
    write_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - tw).count();
    m = file->stored;  // the written bytes, loaded back and measured by the budget search
    tightenings = file->tightenings;
    sections = file->sections;
    if (auto back = load_rig(file->bytes)) stored_rig = std::move(*back);
    size = size_metrics(file->bytes.size(), anim->frame_count(), anim->vertex_count(), anim->triangle_count());
    auto b = vertex_animation_baseline(*anim);
    if (b) baseline = *b;
  }
  const int threads = eo.threads > 0 ? eo.threads : int(std::max(1u, std::thread::hardware_concurrency()));
  if (args->has("--json")) {
    JsonWriter j;
    j.begin_object()
        .field("input", input)
        .field("bones", rig.bone_count())
        .field("frames", anim->frame_count())
        .field("vertices", anim->vertex_count())
        .field("triangles", anim->triangle_count())
        .field("output", output)
        .field("file_bytes", size.file_bytes)
        .field("raw_bytes", size.raw_bytes)
        .field("ratio", size.ratio)
        .field("bpvf", size.bpvf)
        .field("rms", m.rms)
        .field("erms", m.erms)
        .field("kg", m.kg)
        .field("max_err", m.max_err)
        .field("erms_float", result->metrics.erms)
        .field("quantization_tightenings", tightenings)
        .field("quantization_level", quant_level)
        .field("erms_paper", result->paper_erms)
        .field("refine_iterations", result->refine.iterations)
        .field("effort", args->get("--effort", "default"))
        .field("stop_reason", encoder::refine_stop_name(result->refine.stop))
        .field("pieces", result->pieces)
        .field("piece_bridges", result->piece_bridges)
        .field("polish_iterations", result->polish.iterations)
        .field("root", size_t(0));
    if (result->reseed)
      j.field("reseed_rounds_tried", result->reseed->rounds_tried).field("reseed_rounds_kept", result->reseed->rounds_kept);
    if (result->idle_restarts)
      j.field("idle_restarts_tried", result->idle_restarts->rounds_tried).field("idle_restarts_kept", result->idle_restarts->rounds_kept);
    if (result->joint_refit)
      j.field("erms_unattached", result->free_erms).field("attach_iterations", result->joint_refit->iterations);
    j.key("parents").begin_array();
    for (int32_t p : rig.parents) j.value(int(p));
    j.end_array();
    j.key("time_s").begin_object()
        .field("load", load_s)
        .field("clustering", result->time.clustering)
        .field("skinning", result->time.skinning)
        .field("refine", result->time.refine)
        .field("reseed", result->time.reseed)
        .field("idle_restarts", result->time.idle_restarts)
        .field("skeleton", result->time.skeleton)
        .field("attach_joints", result->time.attach_joints)
        .field("polish", result->time.polish)
        .field("write", write_s)
        .field("total", load_s + result->time.total + write_s)
        .end_object();
    j.field("threads", threads);
    if (!output.empty()) {
      j.key("sections").begin_object();
      for (const RigSectionSize& s : sections)
        j.key(s.tag).begin_object().field("bytes", s.bytes).field("without_entropy_stage", s.without_entropy_stage).end_object();
      j.end_object();
    }
    if (!output.empty())
      j.key("baseline").begin_object()
          .field("bytes", baseline.bytes)
          .field("ratio", baseline.ratio)
          .field("erms", baseline.erms)
          .field("frame_by_frame_bytes", baseline.frame_by_frame_bytes)
          .field("delta_bytes", baseline.delta_bytes)
          .field("entropy_stage_bytes", baseline.entropy_stage_bytes)
          .field("entropy_stage_ratio", baseline.entropy_stage_ratio)
          .end_object();
    {
      // Each clip's own figures, of the stored file when there is one.
      const Rig& measured = output.empty() ? rig : stored_rig;
      const std::vector<Clip> clips = measured.clip_list();
      auto per_clip = clip_errors(measured, *anim, 0, eo.threads);
      j.key("clips").begin_array();
      for (size_t c = 0; c < clips.size(); ++c) {
        j.begin_object().field("name", clips[c].name).field("frames", clips[c].frame_count).field("fps", clips[c].fps);
        if (per_clip) j.field("erms", (*per_clip)[c].erms).field("kg", (*per_clip)[c].kg).field("max_err", (*per_clip)[c].max_err);
        j.end_object();
      }
      j.end_array();
    }
    if (searched) j.field("tolerance", tolerance).field("tolerance_met", tolerance_met);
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
    if (!output.empty())
      std::printf("  wrote %s: %zu bytes, ratio %.1f:1, %.3f bits per vertex per frame (float rig erms %.4f); "
                  "16-bit vertex animation: %zu bytes, %.2f:1 (%zu bytes, %.2f:1 through zstd)\n",
                  output.c_str(), size.file_bytes, size.ratio, size.bpvf, result->metrics.erms, baseline.bytes, baseline.ratio,
                  baseline.entropy_stage_bytes, baseline.entropy_stage_ratio);
    std::printf("  time: load %.3f s, clustering %.3f s, skinning %.3f s, refine %.3f s (%d iterations), skeleton %.4f s\n",
                load_s, result->time.clustering, result->time.skinning, result->time.refine, result->refine.iterations,
                result->time.skeleton);
    if (result->reseed)
      std::printf("  bone re-seeding in %.3f s: %d of %d rounds kept\n", result->time.reseed, result->reseed->rounds_kept,
                  result->reseed->rounds_tried);
    if (result->idle_restarts)
      std::printf("  idle bones restarted in %.3f s: %d of %d rounds kept\n", result->time.idle_restarts,
                  result->idle_restarts->rounds_kept, result->idle_restarts->rounds_tried);
    if (result->joint_refit)
      std::printf("  joints attached in %.3f s (%d iterations): erms %.4f before\n", result->time.attach_joints,
                  result->joint_refit->iterations, result->free_erms);
    if (result->polish.iterations > 0)
      std::printf("  polished after the skeleton in %.3f s (%d iterations)\n", result->time.polish, result->polish.iterations);
  }
  return 0;
}

}  // namespace ossify::cli
