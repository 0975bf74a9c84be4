// libFuzzer target for the .oss loader. Every input is loaded twice: as it is (the container checks
// must reject it cleanly) and with its checksums recomputed, so that mutations reach the section
// decoders behind the CRCs. Either way load_rig must return a valid Rig or an Error. A rig that
// loads goes on to the exports an artist runs on it: glTF must give bytes or an Error (never
// throw), and the DCC scripts' data must stay one ASCII string that no name can end.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "ossify/formats/crc32.h"
#include "ossify/formats/dcc_scripts.h"
#include "ossify/formats/gltf_export.h"
#include "ossify/formats/rig_file.h"

namespace {

uint32_t get_u32(const std::vector<uint8_t>& b, size_t o) {
  return uint32_t(b[o]) | uint32_t(b[o + 1]) << 8 | uint32_t(b[o + 2]) << 16 | uint32_t(b[o + 3]) << 24;
}
void put_u32(std::vector<uint8_t>& b, size_t o, uint32_t v) {
  for (int i = 0; i < 4; ++i) b[o + size_t(i)] = uint8_t(v >> (8 * i));
}

// Rewrites the file size, the section checksums and the header checksum where the table lets us.
void fix_checksums(std::vector<uint8_t>& b) {
  if (b.size() < 24) return;
  put_u32(b, 8, uint32_t(b.size()));
  put_u32(b, 12, 0);
  const uint32_t count = get_u32(b, 16);
  if (count > 64 || 24 + 16 * size_t(count) > b.size()) return;
  for (uint32_t s = 0; s < count; ++s) {
    const size_t e = 24 + 16 * size_t(s);
    const size_t off = get_u32(b, e + 4), size = get_u32(b, e + 8);
    if (off <= b.size() && size <= b.size() - off) put_u32(b, e + 12, ossify::crc32(std::span(b).subspan(off, size)));
  }
  uint32_t crc = ossify::crc32(std::span(b).subspan(0, 20));
  crc = ossify::crc32(std::span(b).subspan(24, 16 * size_t(count)), crc);
  put_u32(b, 20, crc);
}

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
  fix_checksums(fixed);
  check(fixed);
  return 0;
}
