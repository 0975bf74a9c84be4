// FBX and Collada through assimp: the fixtures of Debian's assimp-testmodels bake, and a Collada
// written from a glTF character bakes to the glTF bake's frames.
#include <gtest/gtest.h>

#include <assimp/Exporter.hpp>
#include <assimp/Importer.hpp>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <cmath>
#include <filesystem>

#include "ossify/formats/assimp_bake.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/gltf_bake.h"
#include "ossify/formats/load_animation.h"
#include "ossify/formats/source_look.h"
#include "test_support.h"

namespace fs = std::filesystem;

namespace ossify {
namespace {

const std::string kModels = "/usr/share/assimp/models";

// The assimp-testmodels fixture at `rel`, or a skip (a failure under OSSIFY_REQUIRE_DATA).
#define REQUIRE_FIXTURE(rel)                                                                     \
  const std::string fixture = kModels + "/" + (rel);                                             \
  if (!fs::exists(fixture)) {                                                                    \
    if (test::data_required()) FAIL() << fixture << " is missing (install assimp-testmodels)";   \
    GTEST_SKIP() << fixture << " is missing: install Debian's assimp-testmodels (scripts/setup.sh)"; \
  }

TEST(AssimpBake, SkinnedFbxBakesWithItsSkeletonAndClip) {
  REQUIRE_FIXTURE("FBX/animation_with_skeleton.fbx");
  auto anim = load_mesh_animation(fixture);
  ASSERT_TRUE(anim) << anim.message();
  EXPECT_EQ(anim->frame_count(), 26u) << "20 ticks at 24 per second, baked at 30 fps";
  EXPECT_EQ(anim->vertex_count(), 2464u);
  EXPECT_EQ(anim->reference.joint_names.size(), 14u);
  EXPECT_EQ(anim->source.parts.size(), 1u);
  // The frames move, and stay the size of the rest mesh.
  const double d = bounding_box_diagonal(anim->rest);
  double moved = 0;
  for (size_t n = 0; n < anim->rest.size(); ++n) moved = std::max(moved, double(std::fabs(anim->frame(25)[n] - anim->frame(0)[n])));
  EXPECT_GT(moved, 1e-3 * d);
  EXPECT_NEAR(bounding_box_diagonal(anim->frame(0)), d, 0.5 * d);
  auto clips = list_assimp_clips(fixture);
  ASSERT_TRUE(clips);
  EXPECT_EQ(*clips, std::vector<std::string>{"Armature|ArmatureAction"});
  LoadOptions o;
  o.clip = "no such";
  auto bad = load_mesh_animation(fixture, o);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.message().find("no animation 'no such' (clips: 0=Armature|ArmatureAction)"), std::string::npos) << bad.message();
}

// The look of an FBX source: its vertices in the bake's order, each with its first UV (v flipped
// to glTF's top-left origin) and its unit normal, every triangle with its mesh's material.
TEST(AssimpBake, FbxLookFollowsTheBakesVertices) {
  REQUIRE_FIXTURE("FBX/animation_with_skeleton.fbx");
  auto anim = load_mesh_animation(fixture);
  ASSERT_TRUE(anim) << anim.message();
  Rig rig;
  rig.rest_positions = anim->rest;
  rig.triangles = anim->triangles;
  rig.source = anim->source;
  auto look = read_source_look(fixture, anim->source, rig);
  ASSERT_TRUE(look) << look.message();
  ASSERT_EQ(look->positions.size(), anim->rest.size());
  for (size_t n = 0; n < anim->rest.size(); ++n) EXPECT_FLOAT_EQ(look->positions[n], anim->rest[n]);
  Assimp::Importer importer;
  const aiScene* scene = importer.ReadFile(fixture, aiProcess_Triangulate | aiProcess_JoinIdenticalVertices);
  ASSERT_NE(scene, nullptr);
  const aiMesh* mesh = scene->mMeshes[0];
  ASSERT_TRUE(mesh->HasTextureCoords(0));
  ASSERT_EQ(look->uvs.size(), 2 * size_t(mesh->mNumVertices));
  for (unsigned v = 0; v < mesh->mNumVertices; ++v) {
    EXPECT_FLOAT_EQ(look->uvs[2 * v], mesh->mTextureCoords[0][v].x);
    EXPECT_FLOAT_EQ(look->uvs[2 * v + 1], 1.0f - mesh->mTextureCoords[0][v].y);
    const float* n = &look->normals[3 * v];
    EXPECT_NEAR(n[0] * n[0] + n[1] * n[1] + n[2] * n[2], 1.0f, 1e-5f);
  }
  ASSERT_EQ(look->materials.size(), scene->mNumMaterials);
  for (uint32_t m : look->triangle_materials) EXPECT_EQ(m, mesh->mMaterialIndex);
}

TEST(AssimpBake, NodeAnimatedColladaBakesEveryPiece) {
  REQUIRE_FIXTURE("Collada/anims_with_full_rotations_between_keys.DAE");
  auto anim = load_mesh_animation(fixture);
  ASSERT_TRUE(anim) << anim.message();
  EXPECT_EQ(anim->source.parts.size(), 64u) << "one part per mesh node";
  EXPECT_GT(anim->frame_count(), 300u);
}

TEST(AssimpBake, AStaticFileAndEveryTruncationAreRefusedWithTheirName) {
  REQUIRE_FIXTURE("FBX/huesitos.fbx");
  auto none = load_mesh_animation(kModels + "/FBX/box.fbx");
  ASSERT_FALSE(none);
  EXPECT_NE(none.message().find("box.fbx: has no animation"), std::string::npos) << none.message();
  auto bytes = read_file(fixture);
  ASSERT_TRUE(bytes);
  const std::span<const uint8_t> all(reinterpret_cast<const uint8_t*>(bytes->data()), bytes->size());
  for (size_t n = 0; n < all.size(); n += 1 + all.size() / 97) {
    auto r = bake_assimp_memory(all.subspan(0, n), "fbx", "cut.fbx");
    if (!r) {
      EXPECT_NE(r.message().find("cut.fbx"), std::string::npos) << r.message();
    }
  }
  auto whole = bake_assimp_memory(all, "fbx", "whole.fbx");
  EXPECT_TRUE(whole) << whole.message();
}

// A 14 KB Collada file from a fuzzing run (tests/data/fuzzed_slow_collada.dae) that keeps assimp
// busy for 22 s: the child that reads it first gets 4 s plus 1 s per MiB, and the file is
// refused, named, instead of holding the caller.
TEST(AssimpBake, AFileAssimpCannotFinishIsRefusedWithItsName) {
  const std::string path = std::string(OSSIFY_SOURCE_DIR) + "/tests/data/fuzzed_slow_collada.dae";
  auto r = load_mesh_animation(path);
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("fuzzed_slow_collada.dae: invalid dae file: assimp did not finish reading it within 4 s"),
            std::string::npos)
      << r.message();
}

// The bundled CesiumMan written as Collada by assimp's own exporter: every triangle corner at
// every frame where the glTF bake puts it. (assimp 5.2's Collada writer stores its millisecond
// ticks as seconds; the clip's length says by how much, and the bake rate follows.)
TEST(AssimpBake, ColladaOfAGltfCharacterBakesToTheGltfFrames) {
  test::ScratchDir dir;
  Assimp::Importer importer;
  const aiScene* scene = importer.ReadFile(test::bundled_cesium_man(), 0);
  ASSERT_NE(scene, nullptr) << importer.GetErrorString();
  Assimp::Exporter exporter;
  ASSERT_EQ(exporter.Export(scene, "collada", dir / "man.dae"), AI_SUCCESS) << exporter.GetErrorString();
  auto gltf = bake_gltf(test::bundled_cesium_man(), {30.0f, ""});
  ASSERT_TRUE(gltf) << gltf.message();
  Assimp::Importer again;
  const aiScene* dae = again.ReadFile(dir / "man.dae", 0);
  ASSERT_NE(dae, nullptr);
  ASSERT_EQ(dae->mNumAnimations, 1u);
  const double dae_seconds = dae->mAnimations[0]->mDuration / dae->mAnimations[0]->mTicksPerSecond;
  const double stretch = dae_seconds / (scene->mAnimations[0]->mDuration / scene->mAnimations[0]->mTicksPerSecond);
  auto collada = bake_assimp(dir / "man.dae", {float(30.0 / stretch), ""});
  ASSERT_TRUE(collada) << collada.message();
  ASSERT_EQ(collada->frame_count(), gltf->frame_count());
  ASSERT_EQ(collada->triangles.size(), gltf->triangles.size());
  const double d = bounding_box_diagonal(gltf->frame(0));
  double worst = 0;
  for (size_t k = 0; k < gltf->frame_count(); ++k) {
    for (size_t n = 0; n < gltf->triangles.size(); ++n)
      for (int c = 0; c < 3; ++c)
        worst = std::max(worst, double(std::fabs(collada->frame(k)[3 * collada->triangles[n] + size_t(c)] -
                                                 gltf->frame(k)[3 * gltf->triangles[n] + size_t(c)])));
  }
  EXPECT_LT(worst, 1e-4 * d) << "worst corner difference over every frame";
}

}  // namespace
}  // namespace ossify
