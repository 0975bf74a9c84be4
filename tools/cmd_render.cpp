// ossify render OUT.oss --frame K -o X.png [--clip NAME|INDEX] [--size WxH] [--color-by bone|error] [--input INPUT]
//               [--side-by-side] [--no-skeleton] [--egl-platform P]
// Offscreen GL picture of the skinned rig at frame K, coloured by dominant bone or by the per-vertex
// error against INPUT, with the skeleton on top and optionally the input frame beside it.
#include <stb/stb_image_write.h>

#include <algorithm>
#include <cmath>
#include <optional>

#include "commands.h"
#include "json_writer.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/rig_file.h"
#include "ossify/formats/rig_pose.h"
#include "ossify/formats/rig_reconstruction.h"
#include "ossify/runtime/animation_jobs.h"
#include "ossify/runtime/fast_skinning_job.h"
#include "ossify/runtime/gpu_renderer.h"
#include "ossify/runtime/player.h"

namespace ossify::cli {
namespace {

// Well-separated hues for bone j (golden-ratio steps), as RGB in [0, 1].
void bone_color(size_t j, float rgb[3]) {
  const float h = std::fmod(0.13f + 0.61803399f * float(j), 1.0f) * 6.0f, s = 0.65f, v = 0.95f;
  const int i = int(h);
  const float f = h - float(i), p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  const float table[6][3] = {{v, t, p}, {q, v, p}, {p, v, t}, {p, q, v}, {t, p, v}, {v, p, q}};
  std::copy_n(table[i % 6], 3, rgb);
}

// Blue (no error) through green and yellow to red (the scale's top), for u in [0, 1].
void heat_color(float u, float rgb[3]) {
  u = std::clamp(u, 0.0f, 1.0f);
  rgb[0] = std::clamp(2.0f * u - 0.5f, 0.0f, 1.0f);
  rgb[1] = std::clamp(u < 0.5f ? 2.0f * u : 2.0f * (1.0f - u) + 0.2f, 0.0f, 1.0f);
  rgb[2] = std::clamp(1.0f - 2.0f * u, 0.0f, 1.0f);
}

void append_bytes(void* context, void* data, int size) {
  auto* out = static_cast<std::vector<uint8_t>*>(context);
  out->insert(out->end(), static_cast<uint8_t*>(data), static_cast<uint8_t*>(data) + size);
}

}  // namespace

int run_render(int argc, char** argv) {
  auto args = parse_or_report("render", argc, argv);
  if (!args) return 2;
  if (args->positional().size() != 1 || !args->has("-o") || !args->has("--frame")) {
    std::fprintf(stderr, "ossify render: expected OUT.oss --frame K -o X.png\n");
    return 2;
  }
  const std::string rig_path = args->positional()[0], output = args->get("-o");
  const std::string color_by = args->get("--color-by").empty() ? "bone" : args->get("--color-by");
  if (color_by != "bone" && color_by != "error") {
    std::fprintf(stderr, "ossify render: --color-by takes bone or error\n");
    return 2;
  }
  int width = 800, height = 600;
  if (args->has("--size")) {
    const std::string s = args->get("--size");
    if (std::sscanf(s.c_str(), "%dx%d", &width, &height) != 2 || width < 16 || height < 16 || width > 8192 || height > 8192) {
      std::fprintf(stderr, "ossify render: --size takes WxH, 16..8192 each, got '%s'\n", s.c_str());
      return 2;
    }
  }
  const bool side = args->has("--side-by-side");
  if ((side || color_by == "error") && !args->has("--input")) {
    std::fprintf(stderr, "ossify render: --side-by-side and --color-by error need --input INPUT\n");
    return 2;
  }
  auto rig = read_rig_file(rig_path);
  if (!rig) return fail("render", rig.message());
  // --clip picks the rig's clip (and, for a glTF --input, the animation baked beside it); --frame
  // counts from that clip's first frame.
  const std::vector<Clip> clips = rig->clip_list();
  const int clip_index = args->has("--clip") ? find_clip(clips, args->get("--clip")) : 0;
  if (clip_index < 0) return fail("render", rig_path + " has no clip " + args->get("--clip"));
  const Clip& clip = clips[size_t(clip_index)];
  const long frame = args->integer("--frame", 0, 0, 1 << 30);
  if (size_t(frame) >= clip.frame_count)
    return fail("render", rig_path + ": clip " + clip.name + " has " + std::to_string(clip.frame_count) + " frames; --frame " +
                              std::to_string(frame) + " is past the end");
  const size_t global = clip.first_frame + size_t(frame);  // in the rig's tracks
  // --blend CLIP --weight W: the pose that crossfades from --clip to CLIP, W of the way, both
  // sampled (looping) at this frame's time (the runtime's sampling and blending jobs).
  const bool blend = args->has("--blend");
  const int blend_index = blend ? find_clip(clips, args->get("--blend")) : -1;
  if (blend && blend_index < 0) return fail("render", rig_path + " has no clip " + args->get("--blend"));
  const double weight = args->number("--weight", 0.5, 0.0, 1.0);
  if (blend && args->has("--input")) {
    std::fprintf(stderr, "ossify render: --blend draws a pose no input holds; leave out --input\n");
    return 2;
  }
  std::optional<MeshAnimation> input;
  if (args->has("--input")) {
    auto a = load_mesh_animation(args->get("--input"), load_options(*args));
    if (!a) return fail("render", a.message());
    if (a->vertex_count() != rig->vertex_count() || a->frame_count() != clip.frame_count)
      return fail("render", args->get("--input") + " does not match " + rig_path + " (vertices or frames differ)");
    input = std::move(*a);
  }

  runtime::GpuContextOptions go;
  go.platform = args->get("--egl-platform").empty() ? "auto" : args->get("--egl-platform");
  auto ctx = runtime::GpuContext::create(go);
  if (!ctx) return fail("render", ctx.message());
  const size_t V = rig->vertex_count(), J = rig->bone_count();
  std::vector<uint16_t> unorm(4 * V);
  runtime::weights_to_unorm16(rig->skin_weights, unorm);
  auto skinner = runtime::GpuSkinner::create(**ctx, rig->rest_positions, rig->skin_bones, unorm, J);
  if (!skinner) return fail("render", skinner.message());
  auto renderer = runtime::GpuRenderer::create(*skinner, rig->triangles, width, height);
  if (!renderer) return fail("render", renderer.message());

  // The pose: the palette and each bone's model transform.
  std::vector<runtime::Matrix3x4> palette(J);
  std::vector<float> model_rot(4 * J), model_trans(3 * J);
  std::vector<float> skinned(3 * V), colors(3 * V);
  if (blend) {
    const runtime::ClipLibrary library(*rig);
    std::vector<float> ra(4 * J), ta(3 * J), rb(4 * J), tb(3 * J), rl(4 * J), tl(3 * J);
    const double t = double(frame) / double(clip.fps);
    runtime::SamplingJob{&library.clip(size_t(clip_index)), t, runtime::PlaybackMode::kLoop, ra, ta}.Run();
    runtime::SamplingJob{&library.clip(size_t(blend_index)), t, runtime::PlaybackMode::kLoop, rb, tb}.Run();
    const runtime::BlendLayer layers[] = {{ra, ta, float(1 - weight)}, {rb, tb, float(weight)}};
    runtime::BlendingJob{layers, rl, tl}.Run();
    runtime::LocalToModelJob{rig->parents, rig->joints, rl, tl, model_rot, model_trans, palette}.Run();
    runtime::SkinningJob{palette, rig->rest_positions, rig->skin_bones, rig->skin_weights, skinned}.Run();
  } else {
    runtime::Player player(*rig, size_t(clip_index));
    player.sample(double(frame) / double(clip.fps), runtime::PlaybackMode::kClamp, palette);
    std::copy_n(&rig->rotations[4 * global * J], 4 * J, model_rot.begin());
    std::copy_n(&rig->translations[3 * global * J], 3 * J, model_trans.begin());
    reconstruct_frame(*rig, global, skinned);
  }

  // Colours.
  const double diag = bounding_box_diagonal(rig->rest_positions);
  double error_scale = 0, max_error = 0;
  for (size_t i = 0; i < V; ++i) {
    if (color_by == "bone") {
      size_t best = 0;
      for (size_t s = 1; s < 4; ++s)
        if (rig->skin_weights[4 * i + s] > rig->skin_weights[4 * i + best]) best = s;
      bone_color(rig->skin_bones[4 * i + best], &colors[3 * i]);
    } else {
      const auto f = input->frame(size_t(frame));
      const double e = std::hypot(skinned[3 * i] - f[3 * i], skinned[3 * i + 1] - f[3 * i + 1], skinned[3 * i + 2] - f[3 * i + 2]);
      max_error = std::max(max_error, e);
    }
  }
  if (color_by == "error") {
    error_scale = 0.01 * diag;  // red means 1% of the rest diagonal or more
    const auto f = input->frame(size_t(frame));
    for (size_t i = 0; i < V; ++i) {
      const double e = std::hypot(skinned[3 * i] - f[3 * i], skinned[3 * i + 1] - f[3 * i + 1], skinned[3 * i + 2] - f[3 * i + 2]);
      heat_color(float(e / error_scale), &colors[3 * i]);
    }
  }
  if (Status st = renderer->set_colors(colors); !st) return fail("render", st.message());

  // Camera over what is drawn at this frame, the input too when it is beside the rig.
  std::vector<float> framed = skinned;
  if (side) framed.insert(framed.end(), input->frame(size_t(frame)).begin(), input->frame(size_t(frame)).end());
  const runtime::Viewport left{0, 0, side ? width / 2 : width, height}, right{width / 2, 0, width - width / 2, height};
  float vp[16];
  runtime::fit_camera(framed, float(left.width) / float(left.height), vp);

  if (Status st = renderer->clear(0.12f, 0.12f, 0.14f); !st) return fail("render", st.message());
  if (Status st = renderer->draw_skinned(palette, vp, left); !st) return fail("render", st.message());
  if (!args->has("--no-skeleton")) {
    std::vector<float> joints(3 * J);
    for (size_t j = 0; j < J; ++j) {
      const float* q = &model_rot[4 * j];
      quat_rotate(QuatT<float>{q[0], q[1], q[2], q[3]}, &rig->joints[3 * j], &joints[3 * j]);
      for (int c = 0; c < 3; ++c) joints[3 * j + size_t(c)] += model_trans[3 * j + size_t(c)];
    }
    if (Status st = renderer->draw_skeleton(joints, rig->parents, vp, left); !st) return fail("render", st.message());
  }
  if (side) {
    std::vector<float> grey(3 * V, 0.75f);
    if (color_by == "error")
      if (Status st = renderer->set_colors(grey); !st) return fail("render", st.message());
    if (Status st = renderer->draw_static(input->frame(size_t(frame)), vp, right); !st) return fail("render", st.message());
  }
  std::vector<uint8_t> pixels, png;
  if (Status st = renderer->read_pixels(pixels); !st) return fail("render", st.message());
  if (!stbi_write_png_to_func(append_bytes, &png, width, height, 4, pixels.data(), width * 4))
    return fail("render", output + ": could not encode the PNG");
  if (Status st = write_file_atomic(output, png); !st) return fail("render", st.message());

  if (args->has("--json")) {
    JsonWriter j;
    j.begin_object()
        .field("rig", rig_path)
        .field("output", output)
        .field("frame", size_t(frame))
        .field("clip", clip.name);
    if (blend) j.field("blend", clips[size_t(blend_index)].name).field("weight", weight);
    j
        .field("width", width)
        .field("height", height)
        .field("color_by", color_by)
        .field("backend", "gpu: " + (*ctx)->renderer())
        .field("png_bytes", png.size());
    if (color_by == "error") j.field("error_scale", error_scale).field("max_error", max_error);
    j.end_object();
    std::printf("%s\n", j.str().c_str());
  } else {
    std::fprintf(stderr, "wrote %s (%dx%d, frame %ld, coloured by %s)\n", output.c_str(), width, height, frame, color_by.c_str());
  }
  return 0;
}

}  // namespace ossify::cli
