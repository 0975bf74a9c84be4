#include "ossify/formats/load_animation.h"

#include <algorithm>
#include <filesystem>

#include "ossify/formats/assimp_bake.h"
#include "ossify/formats/gltf_bake.h"
#include "ossify/formats/obj_mesh.h"
#include "ossify/formats/obj_sequence.h"
#include "ossify/formats/point_cache.h"
#include "ossify/formats/weld.h"
#include "path_kind.h"

namespace fs = std::filesystem;

namespace ossify {

using detail::lower_extension;

namespace {
bool is_gltf(const std::string& path) { return detail::is_gltf_path(path); }

// Inputs baked from a scene with named animations: glTF, and FBX or Collada through assimp.
bool is_scene(const std::string& path) { return is_gltf(path) || is_assimp_input(path); }

Result<std::vector<std::string>> list_clips(const std::string& path) {
  return is_gltf(path) ? list_gltf_clips(path) : list_assimp_clips(path);
}

// The name of the glTF animation `which` selects among `listed` (list_gltf_clips: a name or an
// index; empty: the first), "animation N" for an unnamed one, or `stem` when there are none.
std::string gltf_clip_name(const std::vector<std::string>& listed, const std::string& which, const std::string& stem) {
  if (listed.empty()) return stem;
  size_t at = 0;
  for (size_t n = 0; n < listed.size(); ++n)
    if (listed[n] == which || std::to_string(n) == which) {
      at = n;
      break;
    }
  return listed[at].empty() ? "animation " + std::to_string(at) : listed[at];
}

}  // namespace

Result<MeshAnimation> load_mesh_animation(const std::string& input, const LoadOptions& options,
                                          const ProgressFn& progress) {
  std::error_code ec;
  if (!fs::exists(input, ec)) return Error{input + ": no such file or folder"};
  if (!(options.fps > 0 && options.fps <= 10000)) return Error{input + ": --fps must be in (0, 10000]"};
  Result<MeshAnimation> anim = Error{""};
  const std::string ext = lower_extension(input);
  if (fs::is_directory(input, ec)) anim = read_obj_sequence(input, progress);
  else if (ext == ".pc2") anim = read_pc2(input, options.rest_obj, options.fps);
  else if (ext == ".mdd") anim = read_mdd(input, options.rest_obj, options.fps);
  else if (ext == ".gltf" || ext == ".glb") anim = bake_gltf(input, {options.fps, options.clip});
  else if (is_assimp_input(input)) anim = bake_assimp(input, {options.fps, options.clip});
  else return Error{input + ": unknown input type (expected a folder of .obj frames, .pc2, .mdd, .gltf, .glb, .fbx or .dae)"};
  if (!anim) return anim;

  // An explicit --rest replaces the rest mesh of folders and glTF files too.
  if (!options.rest_obj.empty() && ext != ".pc2" && ext != ".mdd") {
    auto rest = read_obj(options.rest_obj);
    if (!rest) return rest.error();
    if (rest->positions.size() != anim->rest.size())
      return Error{options.rest_obj + ": has " + std::to_string(rest->positions.size() / 3) + " vertices but " + input +
                   " has " + std::to_string(anim->vertex_count())};
    if (rest->triangles != anim->triangles) return Error{options.rest_obj + ": its faces differ from those of " + input};
    anim->rest = std::move(rest->positions);
    anim->rest_is_separate = true;
  }
  if (anim->frame_count() == 0) return Error{input + ": has no frames"};
  if (!anim->source.empty())
    if (Status st = stamp_source(anim->source, anim->source.path); !st) return Error{st.message()};
  if (options.weld) return std::move(weld_coincident_vertices(*anim).animation);
  return anim;
}

Result<MeshAnimation> load_clips(const std::vector<std::string>& inputs, const LoadOptions& options,
                                 const std::vector<std::string>& clips, const ProgressFn& progress) {
  if (inputs.empty()) return Error{"no input"};
  const bool single = inputs.size() == 1 && clips.size() <= 1 && (clips.empty() || clips[0] != "all");
  if (single) {
    LoadOptions o = options;
    if (!clips.empty()) o.clip = clips[0];
    auto anim = load_mesh_animation(inputs[0], o, progress);
    // A glTF animation's clip keeps its own name (the source is "file:animation").
    if (anim && anim->clips.empty() && is_scene(inputs[0])) {
      auto listed = list_clips(inputs[0]);
      const std::string name = gltf_clip_name(listed ? *listed : std::vector<std::string>{}, o.clip,
                                              fs::path(inputs[0]).stem().string());
      anim->clips = {Clip{name, anim->fps, 0, anim->frame_count()}};
    }
    return anim;
  }
  LoadOptions part_options = options;
  part_options.weld = false;  // once, on the joined frames
  std::vector<MeshAnimation> parts;
  bool one_gltf = inputs.size() == 1;
  for (const std::string& input : inputs) {
    const std::string ext = lower_extension(input);
    const bool gltf = is_scene(input);
    one_gltf = one_gltf && gltf;
    std::vector<std::string> names;  // the glTF animations to bake, "" for the default
    std::vector<std::string> listed;  // the file's animations, read once
    if (gltf) {
      auto all = list_clips(input);
      if (!all) return all.error();
      listed = std::move(*all);
    }
    if (gltf && !clips.empty()) {
      for (const std::string& c : clips) {
        if (c != "all") {
          names.push_back(c);
          continue;
        }
        if (listed.empty()) return Error{input + ": --clip all, but the file has no animations"};
        // By index: unnamed animations, or two of one name, are still each their own clip.
        for (size_t n = 0; n < listed.size(); ++n) names.push_back(std::to_string(n));
      }
    } else {
      names.push_back(options.clip);
    }
    for (const std::string& name : names) {
      LoadOptions o = part_options;
      o.clip = name;
      auto part = load_mesh_animation(input, o, progress);
      if (!part) return part.error();
      if (part->clips.empty()) {
        const std::string input_stem = fs::path(input).stem().string();
        const std::string clip_name = gltf ? gltf_clip_name(listed, name, input_stem) : input_stem;
        part->clips = {Clip{clip_name, part->fps, 0, part->frame_count()}};
      }
      // A clip of another mesh, refused by its file (join_clips names only the animations).
      if (!parts.empty()) {
        if (part->vertex_count() != parts[0].vertex_count())
          return Error{input + ": " + std::to_string(part->vertex_count()) + " vertices, where " + inputs[0] + " has " +
                       std::to_string(parts[0].vertex_count())};
        if (!same_triangles(part->triangles, parts[0].triangles))
          return Error{input + ": its triangles differ from those of " + inputs[0]};
      }
      parts.push_back(std::move(*part));
    }
  }
  const std::string stem = fs::path(inputs[0]).stem().string();
  auto joined = join_clips(std::move(parts));
  if (!joined) return joined.error();
  if (one_gltf) joined->name = stem;
  joined->fps = joined->clips[0].fps;
  if (options.weld) return std::move(weld_coincident_vertices(*joined).animation);
  return joined;
}

}  // namespace ossify
