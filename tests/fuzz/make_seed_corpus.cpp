// Writes the fuzzers' seed corpora. `make_seed_corpus DIR`: the rig loader's (test rigs in every
// mode, and the frozen v1-v8 files). `make_seed_corpus --inputs DIR`: the input readers' (a small
// animated strip as OBJ, PC2, MDD, .glb and .gltf, the small FBX and Collada files of assimp-testmodels, and a triangle under each glTF sampler, each behind
// fuzz_input_readers' selector byte).
// `make_seed_corpus --encoder DIR`: the encoder's (pseudo-random animations at the largest sizes
// fuzz_encoder decodes, under several settings).
#include <cstdio>
#include <filesystem>
#include <string>
#include <tuple>

#include "../golden_rig_v1.h"
#include "../golden_rig_v2.h"
#include "../golden_rig_v3.h"
#include "../golden_rig_v4.h"
#include "../golden_rig_v5.h"
#include "../golden_rig_v6.h"
#include "../golden_rig_v7.h"
#include "../golden_rig_v8.h"
#include "../golden_rig_v9.h"
#include "../gltf_sampler_fixture.h"
#include "../rig_fixture.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/gltf_export.h"
#include "ossify/formats/obj_mesh.h"
#include "ossify/formats/point_cache.h"
#include "ossify/formats/rig_file.h"
#include "ossify/formats/rig_reconstruction.h"

namespace {

// The readers' seeds: each file behind its selector byte (and a point cache behind its rest OBJ).
int write_input_seeds(const std::string& dir) {
  using namespace ossify;
  const Rig rig = test::chain_rig(6, 3, 4);
  MeshAnimation a;
  a.rest = rig.rest_positions;
  a.triangles = rig.triangles;
  a.frames.resize(rig.frame_count() * rig.rest_positions.size());
  for (size_t k = 0; k < rig.frame_count(); ++k)
    reconstruct_frame(rig, k, std::span<float>(a.frames).subspan(k * a.rest.size(), a.rest.size()));
  const std::string rest_obj = format_obj(a.rest, a.triangles);
  int n = 0;
  auto put = [&](uint8_t selector, const std::string& prefix, std::span<const uint8_t> file) {
    std::vector<uint8_t> bytes{selector};
    bytes.insert(bytes.end(), prefix.begin(), prefix.end());
    bytes.insert(bytes.end(), file.begin(), file.end());
    if (!write_file_atomic(dir + "/input" + std::to_string(n++), bytes)) std::exit(1);
  };
  auto text = [](const std::string& s) { return std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(s.data()), s.size()); };
  // OBJ: as written, and with what other exporters emit (comments, texture and normal indices,
  // negative indices, a quad, a w coordinate).
  put(0, "", text(rest_obj));
  put(0x80, "", text(rest_obj));
  put(0, "", text("# quad\nv 0 0 0 1\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\ng strip\nf 1/1/1 2/1/1 3/1/1 4/1/1\nf -4 -2 -1\n"));
  const std::string rest_prefix{char(rest_obj.size() & 0xff), char(rest_obj.size() >> 8)};
  // A two-frame sequence: the rest, then the last frame.
  const size_t last = (rig.frame_count() - 1) * a.rest.size();
  put(0x40, rest_prefix + rest_obj,
      text(format_obj(std::span<const float>(a.frames).subspan(last, a.rest.size()), a.triangles)));
  const std::string scratch = dir + "/.seed-cache";
  for (int format : {1, 2}) {
    const Status w = format == 1 ? write_pc2(a, scratch) : write_mdd(a, scratch);
    auto bytes = w ? read_file(scratch) : Result<std::string>{Error{w.message()}};
    std::filesystem::remove(scratch);
    if (!bytes) {
      std::fprintf(stderr, "%s\n", bytes.message().c_str());
      std::exit(1);
    }
    put(uint8_t(format), rest_prefix + rest_obj, text(*bytes));
  }
  for (bool binary : {true, false}) {
    auto bytes = export_gltf(rig, binary);
    if (!bytes) {
      std::fprintf(stderr, "%s\n", bytes.message().c_str());
      std::exit(1);
    }
    put(binary ? 3 : 4, "", *bytes);
    put(binary ? 0x83 : 0x84, "", *bytes);
  }
  // The animation samplers the exports never write: STEP and CUBICSPLINE (and LINEAR beside them),
  // each a self-contained .gltf.
  for (const char* interpolation : {"STEP", "LINEAR", "CUBICSPLINE"}) put(4, "", text(test::sampled_triangle(interpolation).gltf));
  // FBX and Collada: the small animated files of Debian's assimp-testmodels, where installed.
  for (auto [selector, file] : {std::pair{5, "FBX/huesitos.fbx"}, {5, "FBX/embedded_ascii/box.FBX"},
                                {6, "Collada/box_nested_animation.dae"}, {6, "Collada/cube_tristrips.dae"}}) {
    auto bytes = read_file(std::string("/usr/share/assimp/models/") + file);
    if (bytes) put(uint8_t(selector), "", text(*bytes));
  }
  std::printf("%d seeds in %s\n", n, dir.c_str());
  return 0;
}

// fuzz_encoder's seeds: its header bytes (sizes, shape, settings), then deterministic noise.
int write_encoder_seeds(const std::string& dir) {
  const uint8_t headers[][6] = {{29, 39, 5, 0x83, 0x40, 0x00}, {29, 39, 5, 0x82, 0x21, 0x01},
                                {12, 20, 3, 0x01, 0x18, 0x14}, {29, 39, 5, 0x84, 0x76, 0x49}};
  uint32_t state = 12345;
  int n = 0;
  for (const auto& header : headers) {
    std::vector<uint8_t> bytes(header, header + 6);
    for (int b = 0; b < 600; ++b) bytes.push_back(uint8_t((state = state * 1664525u + 1013904223u) >> 24));
    if (!ossify::write_file_atomic(dir + "/encoder" + std::to_string(n++), bytes)) std::exit(1);
  }
  std::printf("%d seeds in %s\n", n, dir.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc == 3 && std::string(argv[1]) == "--inputs") return write_input_seeds(argv[2]);
  if (argc == 3 && std::string(argv[1]) == "--encoder") return write_encoder_seeds(argv[2]);
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_seed_corpus [--inputs | --encoder] DIR\n");
    return 2;
  }
  const std::string dir = argv[1];
  int n = 0;
  auto put = [&](std::span<const uint8_t> bytes) {
    if (!ossify::write_file_atomic(dir + "/seed" + std::to_string(n++) + ".oss", bytes)) std::exit(1);
  };
  put(ossify::test::kGoldenRigV1);
  put(ossify::test::kGoldenRigV2);
  put(ossify::test::kGoldenRigV3);
  put(ossify::test::kGoldenRigV4);
  put(ossify::test::kGoldenRigV5);
  put(ossify::test::kGoldenRigV6);
  put(ossify::test::kGoldenRigV6Seamed);
  put(ossify::test::kGoldenRigV7);
  put(ossify::test::kGoldenRigV7Seamed);
  put(ossify::test::kGoldenRigV8);
  put(ossify::test::kGoldenRigV8Seamed);
  put(ossify::test::kGoldenRigV9);
  put(ossify::test::kGoldenRigV9Seamed);
  for (bool lossless : {false, true})
    for (auto [v, j, f] : {std::tuple<int, int, int>{4, 2, 2}, {12, 4, 6}, {30, 300, 3}}) {
      ossify::RigQuantization q;
      q.lossless = lossless;
      auto bytes = ossify::encode_rig_file(ossify::test::chain_rig(v, j, f), q);
      if (!bytes) {
        std::fprintf(stderr, "%s\n", bytes.message().c_str());
        return 1;
      }
      put(*bytes);
    }
  // Version 6's twins, skin copies and renumbering, at the default quantization and at 12-bit weights.
  for (int weight_bits : {8, 12}) {
    ossify::RigQuantization q;
    q.weight_bits = weight_bits;
    auto bytes = ossify::encode_rig_file(ossify::test::seamed_rig(), q);
    if (!bytes) {
      std::fprintf(stderr, "%s\n", bytes.message().c_str());
      return 1;
    }
    put(*bytes);
  }
  std::printf("%d seeds in %s\n", n, dir.c_str());
  return 0;
}
