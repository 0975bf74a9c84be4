// Writes the fuzzer's seed corpus: test rigs in every mode, and the frozen v1 file.
#include <cstdio>
#include <string>
#include <tuple>

#include "../golden_rig_v1.h"
#include "../golden_rig_v2.h"
#include "../golden_rig_v3.h"
#include "../rig_fixture.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/rig_file.h"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_seed_corpus DIR\n");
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
  std::printf("%d seeds in %s\n", n, dir.c_str());
  return 0;
}
