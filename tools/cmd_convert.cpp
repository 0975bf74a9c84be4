#include <algorithm>
#include <filesystem>

#include "commands.h"
#include "json_writer.h"
#include "ossify/formats/obj_sequence.h"
#include "ossify/formats/point_cache.h"
#include "progress_bar.h"

namespace ossify::cli {


int run_convert(int argc, char** argv) {
  auto args = parse_or_report("convert", argc, argv);
  if (!args) return 2;
  if (args->positional().size() != 1 || !args->has("-o")) {
    std::fprintf(stderr, "ossify convert: expected INPUT and -o (X.pc2 | X.mdd | DIR/)\n");
    return 2;
  }
  const std::string input = args->positional()[0], output = args->get("-o");
  std::string ext = std::filesystem::path(output).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  const bool to_dir = ext.empty() || output.back() == '/';
  if (!to_dir && ext != ".pc2" && ext != ".mdd") {
    std::fprintf(stderr, "ossify convert: -o must end in .pc2, .mdd or / (a folder of .obj frames), got '%s'\n", output.c_str());
    return 2;
  }
  ProgressBar bar(args->has("--quiet"));
  auto anim = load_mesh_animation(input, load_options(*args), [&](std::string_view s, double f) { return bar.update(s, f); });
  bar.finish();
  if (!anim) return fail("convert", anim.message());
  Status s = to_dir ? write_obj_sequence(*anim, output, obj_prefix(anim->name))
             : ext == ".pc2" ? write_pc2(*anim, output)
                             : write_mdd(*anim, output);
  if (!s) return fail("convert", s.message());
  if (args->has("--json")) {
    JsonWriter j;
    j.begin_object()
        .field("input", input)
        .field("output", output)
        .field("frames", anim->frame_count())
        .field("vertices", anim->vertex_count())
        .field("triangles", anim->triangle_count())
        .end_object();
    std::printf("%s\n", j.str().c_str());
  } else {
    std::fprintf(stderr, "wrote %s (%zu frames, %zu vertices)\n", output.c_str(), anim->frame_count(), anim->vertex_count());
  }
  return 0;
}

}  // namespace ossify::cli
