// `ossify add-clip RIG.oss INPUT... -o OUT.oss`: fits the bone motion of new clips with the rig's
// mesh, skin and skeleton held exactly as they are, and writes the rig with the clips after its
// own (add_clips_to_rig_file: every other byte stays). Reports each new clip's error.
#include <chrono>
#include <cmath>

#include "commands.h"
#include "json_writer.h"
#include "ossify/encoder/affine_bound.h"
#include "ossify/encoder/refinement.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/rig_file.h"
#include "ossify/formats/rig_reconstruction.h"
#include "progress_bar.h"

namespace ossify::cli {

int run_add_clip(int argc, char** argv) {
  auto args = parse_or_report("add-clip", argc, argv);
  if (!args) return 2;
  if (args->positional().size() < 2) {
    std::fprintf(stderr, "ossify add-clip: expected RIG.oss and at least one INPUT\n");
    return 2;
  }
  const std::string rig_path = args->positional()[0], output = args->get("-o");
  if (output.empty()) {
    std::fprintf(stderr, "ossify add-clip: -o OUT.oss is required\n");
    return 2;
  }
  const std::vector<std::string> inputs(args->positional().begin() + 1, args->positional().end());
  const int threads = int(args->integer("--threads", 0, 0, 256));
  const auto t0 = std::chrono::steady_clock::now();
  auto text = read_file(rig_path);
  if (!text) return fail("add-clip", text.message());
  const std::span<const uint8_t> file(reinterpret_cast<const uint8_t*>(text->data()), text->size());
  auto rig = load_rig(file);
  if (!rig) return fail("add-clip", rig_path + ": " + rig.message());
  ProgressBar bar(args->has("--quiet"));
  auto progress = [&](std::string_view s, double f) { return bar.update(s, f); };
  auto anim = load_clips(inputs, load_options(*args), args->get_all("--clip"), progress);
  bar.finish();
  if (!anim) return fail("add-clip", anim.message());
  if (anim->vertex_count() != rig->vertex_count())
    return fail("add-clip", inputs[0] + ": " + std::to_string(anim->vertex_count()) + " vertices, where " + rig_path + " has " +
                                std::to_string(rig->vertex_count()));
  if (!same_triangles(anim->triangles, rig->triangles))
    return fail("add-clip", inputs[0] + ": its triangles differ from " + rig_path + "'s");
  const double load_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  // The skin as the file holds it; only the transforms are fitted.
  const size_t J = rig->bone_count(), F = anim->frame_count();
  encoder::SkinWeights skin;
  skin.bones = rig->skin_bones;
  skin.weights.assign(rig->skin_weights.begin(), rig->skin_weights.end());
  const auto t1 = std::chrono::steady_clock::now();
  auto fit = encoder::fit_transforms(*anim, skin, J, 10, 1e-6, threads);
  if (!fit) return fail("add-clip", inputs[0] + ": " + fit.message());
  std::vector<float> rotations(4 * F * J), translations(3 * F * J);
  for (size_t n = 0; n < F * J; ++n) encoder::to_track(fit->transforms[n], &rotations[4 * n], &translations[3 * n]);
  const std::vector<Clip> clips = anim->clip_list();
  auto bytes = add_clips_to_rig_file(file, clips, rotations, translations);
  if (!bytes) return fail("add-clip", rig_path + ": " + bytes.message());
  const double fit_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  if (Status st = write_file_atomic(output, *bytes); !st) return fail("add-clip", st.message());
  // Each new clip's error, of the file as written.
  auto stored = load_rig(*bytes);
  if (!stored) return fail("add-clip", output + ": " + stored.message());
  const size_t first_new = stored->clip_list().size() - clips.size();
  auto errors = clip_errors(*stored, *anim, first_new, threads);
  if (!errors) return fail("add-clip", errors.message());
  // What any bone motion could reach with this skin (affine_bound.h), per new clip, in erms: over
  // the rest positions the file skins, measured as clip_errors measures.
  std::vector<float> input_rest = stored->rest_positions;
  std::swap(anim->rest, input_rest);
  auto bound = encoder::affine_bound_squared_errors(*anim, skin, J);
  std::swap(anim->rest, input_rest);
  if (!bound) return fail("add-clip", inputs[0] + ": " + bound.message());
  const double diag = bounding_box_diagonal(stored->rest_positions);
  std::vector<double> bound_erms(clips.size(), 0.0);
  for (size_t c = 0; c < clips.size(); ++c) {
    double sum = 0;
    for (size_t k = clips[c].first_frame; k < clips[c].first_frame + clips[c].frame_count; ++k) sum += (*bound)[k];
    const double n = 3.0 * double(clips[c].frame_count) * double(anim->vertex_count());
    bound_erms[c] = n > 0 && diag > 0 ? 1000.0 * std::sqrt(sum / n) / diag : 0.0;
  }
  if (args->has("--json")) {
    JsonWriter j;
    j.begin_object().field("rig", rig_path).field("output", output).field("file_bytes", bytes->size());
    j.key("clips").begin_array();
    const std::vector<Clip> all = stored->clip_list();
    for (size_t c = 0; c < all.size(); ++c) {
      j.begin_object().field("name", all[c].name).field("frames", all[c].frame_count).field("fps", all[c].fps).field("added", c >= first_new);
      if (c >= first_new) {
        const ErrorMetrics& e = (*errors)[c - first_new];
        j.field("erms", e.erms).field("kg", e.kg).field("max_err", e.max_err).field("erms_affine_bound", bound_erms[c - first_new]);
      }
      j.end_object();
    }
    j.end_array();
    j.field("transform_sweeps", fit->sweeps).field("transform_newton_steps", fit->newton_steps);
    j.key("time_s").begin_object().field("load", load_s).field("fit_and_write", fit_s).field("total", load_s + fit_s).end_object();
    j.end_object();
    std::printf("%s\n", j.str().c_str());
  } else {
    std::printf("%s: %zu clips added, %zu bytes in %s (%.2f s)\n", rig_path.c_str(), clips.size(), bytes->size(), output.c_str(),
                load_s + fit_s);
    for (size_t c = 0; c < clips.size(); ++c)
      std::printf("  %s: %zu frames, erms %.4f (no motion of this skin gets under %.4f), max_err %.6g\n", clips[c].name.c_str(),
                  clips[c].frame_count, (*errors)[c].erms, bound_erms[c], (*errors)[c].max_err);
  }
  return 0;
}

}  // namespace ossify::cli
