#include <chrono>

#include "commands.h"
#include "json_writer.h"
#include "ossify/formats/mesh_animation.h"
#include "progress_bar.h"

namespace ossify::cli {

int run_info(int argc, char** argv) {
  std::set<std::string> values = kInputOptions;
  auto args = parse_or_report("info", argc, argv, values, {"--weld"});
  if (!args) return 2;
  if (args->positional().size() != 1) {
    std::fprintf(stderr, "ossify info: expected one INPUT\n");
    return 2;
  }
  const std::string input = args->positional()[0];
  LoadOptions options = load_options(*args);
  ProgressBar bar(args->has("--quiet"));
  auto t0 = std::chrono::steady_clock::now();
  auto anim = load_mesh_animation(input, options, [&](std::string_view s, double f) { return bar.update(s, f); });
  double load_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  bar.finish();
  if (!anim) return fail("info", anim.message());
  const double diag = bounding_box_diagonal(anim->rest);
  if (args->has("--json")) {
    JsonWriter j;
    j.begin_object()
        .field("input", input)
        .field("name", anim->name)
        .field("frames", anim->frame_count())
        .field("vertices", anim->vertex_count())
        .field("triangles", anim->triangle_count())
        .field("fps", double(anim->fps))
        .field("bbox_diag", diag)
        .field("rest_is_separate", anim->rest_is_separate)
        .field("reference_joints", anim->reference.parents.size())
        .field("load_s", load_s)
        .end_object();
    std::printf("%s\n", j.str().c_str());
  } else {
    std::printf("%s: %zu frames, %zu vertices, %zu triangles, %g fps, rest diagonal %.6g%s (loaded in %.3f s)\n",
                input.c_str(), anim->frame_count(), anim->vertex_count(), anim->triangle_count(), double(anim->fps), diag,
                anim->rest_is_separate ? ", separate rest mesh" : ", rest = frame 0", load_s);
    if (!anim->reference.parents.empty())
      std::printf("  authored skeleton: %zu joints\n", anim->reference.parents.size());
  }
  return 0;
}

}  // namespace ossify::cli
