#include "ossify/formats/load_animation.h"

#include <algorithm>
#include <filesystem>

#include "ossify/formats/gltf_bake.h"
#include "ossify/formats/obj_mesh.h"
#include "ossify/formats/obj_sequence.h"
#include "ossify/formats/point_cache.h"
#include "ossify/formats/weld.h"

namespace fs = std::filesystem;

namespace ossify {

namespace {
std::string lower_extension(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  return ext;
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
  else return Error{input + ": unknown input type (expected a folder of .obj frames, .pc2, .mdd, .gltf or .glb)"};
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
  if (options.weld) return std::move(weld_coincident_vertices(*anim).animation);
  return anim;
}

}  // namespace ossify
