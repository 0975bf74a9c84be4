// CRC-32 (the zlib / PNG polynomial 0xEDB88320, reflected, initial and final XOR 0xFFFFFFFF).
// The .oss container checksums every section with it: it is the checksum every tool already has
// (python3's zlib.crc32, `crc32` from libarchive-zip-perl), it detects every burst error of up to 32
// bits, and slicing-by-8 runs at several GB/s, far faster than the section decoders behind it.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

namespace ossify {

// CRC-32 of `bytes`, continuing from `crc` (pass the previous result to checksum in pieces; 0 to
// start). crc32(empty) == 0; crc32("123456789") == 0xCBF43926.
uint32_t crc32(std::span<const uint8_t> bytes, uint32_t crc = 0);

}  // namespace ossify
