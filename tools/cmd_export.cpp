// ossify export OUT.oss (--gltf X.glb|X.gltf | --maya X.py | --blender X.py | --obj DIR | --pc2 X.pc2)...
//                       [--source FILE | --bare]
// Several targets may be given at once; each is written atomically. The glTF and the scripts carry
// the look of the rig's source (its own file, or --source) when it is there and unchanged.
#include "commands.h"
#include "json_writer.h"
#include "ossify/formats/dcc_scripts.h"
#include "ossify/formats/gltf_export.h"
#include "ossify/formats/obj_sequence.h"
#include "ossify/formats/point_cache.h"
#include "ossify/formats/rig_file.h"
#include "ossify/formats/rig_reconstruction.h"
#include "ossify/formats/source_look.h"

#include <optional>

namespace ossify::cli {
namespace {

// The rig's reconstruction of every frame, as a mesh animation.
MeshAnimation reconstruction(const Rig& rig) {
  MeshAnimation a;
  a.rest = rig.rest_positions;
  a.triangles = rig.triangles;
  a.fps = rig.fps;
  a.name = rig.source_name.empty() ? "ossify" : rig.source_name;
  a.frames.resize(rig.frame_count() * rig.rest_positions.size());
  for (size_t k = 0; k < rig.frame_count(); ++k) reconstruct_frame(rig, k, a.frame(k));
  return a;
}

// The look the exports carry: --source's (an error when it is not the rig's), else the rig's own
// source when it is still there and unchanged (a warning and the bare export when not).
Result<std::optional<SourceLook>> pick_look(const Args& args, const Rig& rig) {
  if (args.has("--bare")) return std::optional<SourceLook>{};
  if (args.has("--source")) {
    const std::string source = args.get("--source");
    auto link = link_for(rig, source);
    if (!link) return link.error();
    auto look = read_source_look(source, *link, rig);
    // A copy re-saved with the rig's mesh in another layout: its own link, when that fits.
    if (!look && !rig.source.empty()) {
      auto own = read_source_link(source);
      if (own && *own != *link)
        if (auto again = read_source_look(source, *own, rig)) look = std::move(again);
    }
    if (!look) return look.error();
    return std::optional<SourceLook>(std::move(*look));
  }
  if (rig.source.empty()) return std::optional<SourceLook>{};
  if (Status st = source_unchanged(rig.source); !st) {
    std::fprintf(stderr, "ossify export: warning: %s; writing the bare mesh (give --source FILE for another copy)\n",
                 st.message().c_str());
    return std::optional<SourceLook>{};
  }
  auto look = read_source_look(rig.source.path, rig.source, rig);
  if (!look) {
    std::fprintf(stderr, "ossify export: warning: %s; writing the bare mesh\n", look.message().c_str());
    return std::optional<SourceLook>{};
  }
  return std::optional<SourceLook>(std::move(*look));
}

}  // namespace

int run_export(int argc, char** argv) {
  const std::vector<std::string> targets = {"--gltf", "--maya", "--blender", "--obj", "--pc2"};
  auto args = parse_or_report("export", argc, argv);
  if (!args) return 2;
  bool any = false;
  for (auto& t : targets) any |= args->has(t);
  if (args->positional().size() != 1 || !any) {
    std::fprintf(stderr, "ossify export: expected OUT.oss and at least one of --gltf X.glb|X.gltf, --maya X.py, "
                         "--blender X.py, --obj DIR, --pc2 X.pc2\n");
    return 2;
  }
  const std::string path = args->positional()[0];
  if (args->has("--source") && args->has("--bare")) {
    std::fprintf(stderr, "ossify export: --source and --bare exclude each other\n");
    return 2;
  }
  auto rig = read_rig_file(path);
  if (!rig) return fail("export", rig.message());
  // Only the glTF and the scripts carry a look; the frame exports never read the source.
  const bool wants_look = args->has("--gltf") || args->has("--maya") || args->has("--blender");
  auto picked = wants_look ? pick_look(*args, *rig) : Result<std::optional<SourceLook>>(std::optional<SourceLook>{});
  if (!picked) return fail("export", picked.message());
  const SourceLook* look = picked->has_value() ? &**picked : nullptr;
  std::vector<std::pair<std::string, std::string>> written;
  if (args->has("--gltf")) {
    if (Status st = write_gltf(args->get("--gltf"), *rig, look); !st) return fail("export", st.message());
    written.push_back({"gltf", args->get("--gltf")});
  }
  if (args->has("--maya")) {
    if (Status st = write_maya_script(args->get("--maya"), *rig, look); !st) return fail("export", st.message());
    written.push_back({"maya", args->get("--maya")});
  }
  if (args->has("--blender")) {
    if (Status st = write_blender_script(args->get("--blender"), *rig, look); !st) return fail("export", st.message());
    written.push_back({"blender", args->get("--blender")});
  }
  if (args->has("--obj") || args->has("--pc2")) {
    const MeshAnimation a = reconstruction(*rig);
    if (args->has("--obj")) {
      if (Status st = write_obj_sequence(a, args->get("--obj"), obj_prefix(a.name)); !st) return fail("export", st.message());
      written.push_back({"obj", args->get("--obj")});
    }
    if (args->has("--pc2")) {
      if (Status st = write_pc2(a, args->get("--pc2")); !st) return fail("export", st.message());
      written.push_back({"pc2", args->get("--pc2")});
    }
  }
  if (args->has("--json")) {
    JsonWriter j;
    j.begin_object().field("rig", path).field("bones", rig->bone_count()).field("frames", rig->frame_count());
    j.field("source", look ? look->path : std::string());
    j.key("written").begin_object();
    for (auto& [kind, out] : written) j.field(kind.c_str(), out);
    j.end_object().end_object();
    std::printf("%s\n", j.str().c_str());
  } else {
    for (auto& [kind, out] : written) std::fprintf(stderr, "wrote %s (%s)\n", out.c_str(), kind.c_str());
  }
  return 0;
}

}  // namespace ossify::cli
