// libFuzzer target for the .oss loader. Every input is loaded twice: as it is (the container checks
// must reject it cleanly) and with its checksums recomputed, so that mutations reach the section
// decoders behind the CRCs. Either way load_rig must return a valid Rig or an Error. A rig that
// loads goes on to the exports an artist runs on it: glTF must give bytes or an Error (never
// throw), and the DCC scripts' data must stay one ASCII string that no name can end.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "../rig_bytes.h"
#include "ossify/formats/dcc_scripts.h"
#include "ossify/formats/gltf_export.h"
#include "ossify/formats/rig_file.h"

namespace {

void check(std::span<const uint8_t> bytes) {
  auto rig = ossify::load_rig(bytes);
  if (rig && !ossify::validate_rig(*rig)) std::abort();  // the loader promised a valid rig
  (void)ossify::inspect_rig_file(bytes);
  if (!rig) return;
  for (bool binary : {true, false}) (void)ossify::export_gltf(*rig, binary);
  const std::string json = ossify::rig_json(*rig);
  for (char c : json)
    if (static_cast<unsigned char>(c) >= 0x80 || c == '\'') std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  check({data, size});
  std::vector<uint8_t> fixed(data, data + size);
  ossify::test::reseal(fixed);
  check(fixed);
  return 0;
}
