// Interchange speed: the glTF export with and without the source's look (read_source_look plus
// export_gltf, against export_gltf of the rig's own mesh), and the bakes of the inputs: the bundled
// CesiumMan as glTF, and an FBX and a Collada file from Debian's assimp-testmodels through assimp
// (its child-process probe included).
#include <benchmark/benchmark.h>

#include <filesystem>

#include "ossify/formats/assimp_bake.h"
#include "ossify/formats/gltf_bake.h"
#include "ossify/formats/gltf_export.h"
#include "ossify/formats/load_animation.h"
#include "ossify/formats/source_look.h"

namespace {

const std::string kCesium = std::string(OSSIFY_SOURCE_DIR) + "/samples/data/CesiumMan.glb";

// A rig over the bundled CesiumMan's bind mesh with its source link: one bone, one frame. The
// export's cost is in the mesh, the look and the images, not in the tracks.
ossify::Rig cesium_rig() {
  auto a = ossify::load_mesh_animation(kCesium);
  ossify::Rig rig;
  rig.rest_positions = a->rest;
  rig.triangles = a->triangles;
  for (size_t i = 0; i < a->vertex_count(); ++i) {
    rig.skin_bones.insert(rig.skin_bones.end(), {0, 0, 0, 0});
    rig.skin_weights.insert(rig.skin_weights.end(), {1, 0, 0, 0});
  }
  rig.parents = {-1};
  rig.joints = {0, 0, 0};
  rig.rotations = {0, 0, 0, 1};
  rig.translations = {0, 0, 0};
  rig.source = a->source;
  return rig;
}

void BM_ExportGltfBare(benchmark::State& state) {
  const ossify::Rig rig = cesium_rig();
  for (auto _ : state) benchmark::DoNotOptimize(ossify::export_gltf(rig, true));
}
BENCHMARK(BM_ExportGltfBare)->Unit(benchmark::kMillisecond);

void BM_ExportGltfWithLook(benchmark::State& state) {
  const ossify::Rig rig = cesium_rig();
  for (auto _ : state) {
    auto look = ossify::read_source_look(kCesium, rig.source, rig);
    if (!look) state.SkipWithError(look.message().c_str());
    benchmark::DoNotOptimize(ossify::export_gltf(rig, true, &*look));
  }
}
BENCHMARK(BM_ExportGltfWithLook)->Unit(benchmark::kMillisecond);

void bake(benchmark::State& state, const std::string& path) {
  if (!std::filesystem::exists(path)) {
    state.SkipWithError((path + " is missing (assimp-testmodels)").c_str());
    return;
  }
  for (auto _ : state) {
    auto a = ossify::load_mesh_animation(path);
    if (!a) state.SkipWithError(a.message().c_str());
    benchmark::DoNotOptimize(a);
  }
}
void BM_BakeGltfCesiumMan(benchmark::State& s) { bake(s, kCesium); }
void BM_BakeFbxAnimationWithSkeleton(benchmark::State& s) {
  bake(s, "/usr/share/assimp/models/FBX/animation_with_skeleton.fbx");
}
void BM_BakeColladaFullRotations(benchmark::State& s) {
  bake(s, "/usr/share/assimp/models/Collada/anims_with_full_rotations_between_keys.DAE");
}
BENCHMARK(BM_BakeGltfCesiumMan)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_BakeFbxAnimationWithSkeleton)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_BakeColladaFullRotations)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
