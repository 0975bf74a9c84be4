#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstring>

#include "commands.h"
#include "json_writer.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/rig_file.h"
#include "progress_bar.h"

namespace ossify::cli {
namespace {

bool ends_with(const std::string& s, const char* suffix) {
  const size_t n = std::strlen(suffix);
  return s.size() >= n && std::equal(s.end() - long(n), s.end(), suffix, [](char a, char b) { return std::tolower(a) == b; });
}

int info_rig(const std::string& path, bool json) {
  auto file = read_file(path);
  if (!file) return fail("info", file.message());
  const std::span<const uint8_t> bytes(reinterpret_cast<const uint8_t*>(file->data()), file->size());
  auto info = inspect_rig_file(bytes);
  if (!info) return fail("info", path + ": " + info.message());
  auto t0 = std::chrono::steady_clock::now();
  auto rig = load_rig(bytes);
  const double load_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!rig) return fail("info", path + ": " + rig.message());
  int root = -1;
  for (size_t j = 0; j < rig->bone_count() && root < 0; ++j)
    if (rig->parents[j] < 0) root = int(j);
  const double diag = bounding_box_diagonal(rig->rest_positions);
  if (json) {
    JsonWriter j;
    j.begin_object()
        .field("input", path)
        .field("format", "oss")
        .field("version", size_t(info->version))
        .field("file_bytes", info->file_bytes)
        .field("frames", info->frames)
        .field("vertices", info->vertices)
        .field("triangles", info->triangles)
        .field("fps", double(info->fps))
        .field("bbox_diag", diag)
        .field("bones", info->bones)
        .field("root", root);
    j.key("parents").begin_array();
    for (int32_t p : rig->parents) j.value(int(p));
    j.end_array();
    j.key("sections").begin_object();
    for (auto& s : info->sections) j.field(s.tag.c_str(), size_t(s.bytes));
    j.end_object();
    j.key("quantization").begin_object().field("lossless", info->lossless);
    if (!info->lossless)
      j.field("position_bits", info->position_bits)
          .field("position_step", double(info->position_step))
          .field("rotation_bits", info->rotation_bits)
          .field("translation_step", double(info->translation_step))
          .field("weight_bits", info->weight_bits)
          .field("track_layout", info->version >= 7 ? "per clip" : info->tracks_frame_major ? "frame-major" : "track-major");
    if (!info->bone_rotation_bits.empty()) {
      j.key("bone_rotation_bits").begin_array();
      for (int b : info->bone_rotation_bits) j.value(b);
      j.end_array();
      j.key("bone_translation_shifts").begin_array();
      for (int b : info->bone_translation_shifts) j.value(b);
      j.end_array();
    }
    j.end_object();
    j.key("clips").begin_array();
    for (const Clip& c : info->clips)
      j.begin_object().field("name", c.name).field("frames", c.frame_count).field("fps", double(c.fps)).field("first_frame", c.first_frame).end_object();
    j.end_array();
    // The link to the source file: where it is, whether it is still there unchanged, and how many
    // vertices its own buffers hold.
    const SourceLink& link = rig->source;
    if (link.empty()) {
      j.key("source").null();
    } else {
      j.key("source").begin_object().field("path", link.path).field("unchanged", bool(source_unchanged(link)));
      j.field("parts", link.parts.size()).field("vertices", link.source_vertex_count(rig->vertex_count()));
      j.field("mapped", !link.vertices.empty()).end_object();
    }
    j.field("source_name", info->source_name)
        .field("encoder_settings", info->encoder_settings)
        .field("load_s", load_s)
        .field("load_mb_s", load_s > 0 ? double(info->file_bytes) / load_s / 1e6 : 0.0)
        .end_object();
    std::printf("%s\n", j.str().c_str());
  } else {
    std::printf("%s: Ossify rig v%u, %zu bytes: %zu bones (root %d), %zu frames at %g fps, %zu vertices, %zu triangles\n",
                path.c_str(), info->version, info->file_bytes, info->bones, root, info->frames, double(info->fps),
                info->vertices, info->triangles);
    for (auto& s : info->sections) std::printf("  %s %10u bytes\n", s.tag.c_str(), s.bytes);
    std::printf("  %zu clip%s:", info->clips.size(), info->clips.size() == 1 ? "" : "s");
    for (const Clip& c : info->clips) std::printf(" %s (%zu frames at %g fps)", c.name.c_str(), c.frame_count, double(c.fps));
    std::printf("\n");
    if (info->lossless)
      std::printf("  lossless (float32)\n");
    else
      std::printf("  quantization: positions %d bits (step %g), rotations %d bits, translation step %g, weights %d bits\n",
                  info->position_bits, double(info->position_step), info->rotation_bits, double(info->translation_step),
                  info->weight_bits);
    if (!info->bone_rotation_bits.empty()) {
      const auto [lo, hi] = std::minmax_element(info->bone_rotation_bits.begin(), info->bone_rotation_bits.end());
      const int coarser = int(std::count_if(info->bone_rotation_bits.begin(), info->bone_rotation_bits.end(),
                                            [&](int b) { return b < info->rotation_bits; }));
      std::printf("  per bone: rotations %d..%d bits (%d of %zu bones coarser), translation steps up to %gx\n", *lo, *hi,
                  coarser, info->bone_rotation_bits.size(),
                  std::ldexp(1.0, *std::max_element(info->bone_translation_shifts.begin(), info->bone_translation_shifts.end())));
    }
    if (!info->encoder_settings.empty()) std::printf("  %s\n", info->encoder_settings.c_str());
    if (!rig->source.empty()) {
      const Status here = source_unchanged(rig->source);
      std::printf("  source: %s (%zu vertices in %zu part%s%s)%s\n", rig->source.path.c_str(),
                  rig->source.source_vertex_count(rig->vertex_count()), rig->source.parts.size(),
                  rig->source.parts.size() == 1 ? "" : "s", rig->source.vertices.empty() ? "" : ", mapped onto the rig's",
                  here ? "" : "; moved or changed since");
    }
  }
  return 0;
}

}  // namespace

int run_info(int argc, char** argv) {
  auto args = parse_or_report("info", argc, argv);
  if (!args) return 2;
  if (args->positional().size() != 1) {
    std::fprintf(stderr, "ossify info: expected one INPUT\n");
    return 2;
  }
  const std::string input = args->positional()[0];
  if (ends_with(input, ".oss")) return info_rig(input, args->has("--json"));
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
