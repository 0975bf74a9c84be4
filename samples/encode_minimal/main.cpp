// encode_minimal INPUT OUT.oss [BONES]: the encoder API end to end.
#include <cstdio>
#include <cstdlib>

#include "ossify/encoder/encode.h"
#include "ossify/formats/load_animation.h"
#include "ossify/formats/rig_file.h"

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: encode_minimal INPUT OUT.oss [BONES]\n");
    return 2;
  }
  // 1. Any supported input: an OBJ folder, PC2/MDD (with a rest OBJ), glTF.
  auto animation = ossify::load_mesh_animation(argv[1]);
  if (!animation) {
    std::fprintf(stderr, "%s\n", animation.message().c_str());
    return 1;
  }
  // 2. Encode: bones, skin, skeleton and refinement. A progress callback may stop it early.
  ossify::encoder::EncodeOptions options;
  options.bones = argc > 3 ? std::atoi(argv[3]) : 0;
  if (options.bones <= 0) options.tolerance = 1.5;  // else: the fewest bones within erms 1.5
  auto result = ossify::encoder::encode(*animation, options, [](std::string_view stage, double fraction) {
    std::fprintf(stderr, "\r%-12.*s %3.0f%%", int(stage.size()), stage.data(), 100 * fraction);
    return true;  // false cancels
  });
  std::fprintf(stderr, "\n");
  if (!result) {
    std::fprintf(stderr, "%s\n", result.message().c_str());
    return 1;
  }
  // 3. Store it: quantized, checksummed, written atomically.
  if (ossify::Status st = ossify::write_rig_file(argv[2], result->rig); !st) {
    std::fprintf(stderr, "%s\n", st.message().c_str());
    return 1;
  }
  std::printf("%s: %zu bones, erms %.3f, written to %s\n", argv[1], result->rig.bone_count(), result->metrics.erms, argv[2]);
  return 0;
}
