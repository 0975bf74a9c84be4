// Byte-level access to .oss files for the tests and the loader's fuzz target: resealing a file
// after a change (its size, section checksums and header checksum recomputed, so that the change
// reaches the section decoders behind the CRCs), and taking a file apart into its sections and
// putting it back together.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "ossify/formats/crc32.h"

namespace ossify::test {

inline uint32_t get_u32(std::span<const uint8_t> b, size_t o) {
  return uint32_t(b[o]) | uint32_t(b[o + 1]) << 8 | uint32_t(b[o + 2]) << 16 | uint32_t(b[o + 3]) << 24;
}
inline void put_u32(std::vector<uint8_t>& b, size_t o, uint32_t v) {
  for (int i = 0; i < 4; ++i) b[o + size_t(i)] = uint8_t(v >> (8 * i));
}

// Rewrites the file size, the section checksums and the header checksum where the table lets us.
inline void reseal(std::vector<uint8_t>& b) {
  if (b.size() < 24) return;
  put_u32(b, 8, uint32_t(b.size()));
  put_u32(b, 12, 0);
  const uint32_t count = get_u32(b, 16);
  if (count > 64 || 24 + 16 * size_t(count) > b.size()) return;
  for (uint32_t s = 0; s < count; ++s) {
    const size_t e = 24 + 16 * size_t(s);
    const size_t off = get_u32(b, e + 4), size = get_u32(b, e + 8);
    if (off <= b.size() && size <= b.size() - off) put_u32(b, e + 12, crc32(std::span(b).subspan(off, size)));
  }
  uint32_t crc = crc32(std::span(b).subspan(0, 20));
  crc = crc32(std::span(b).subspan(24, 16 * size_t(count)), crc);
  put_u32(b, 20, crc);
}

// A well-formed file's sections, in file order (empty when the table does not parse).
inline std::vector<std::vector<uint8_t>> sections_of(std::span<const uint8_t> b) {
  std::vector<std::vector<uint8_t>> out;
  if (b.size() < 24) return out;
  const uint32_t count = get_u32(b, 16);
  if (count > 64 || 24 + 16 * size_t(count) > b.size()) return out;
  for (uint32_t s = 0; s < count; ++s) {
    const size_t e = 24 + 16 * size_t(s), off = get_u32(b, e + 4), size = get_u32(b, e + 8);
    if (off > b.size() || size > b.size() - off) return {};
    out.emplace_back(b.begin() + std::ptrdiff_t(off), b.begin() + std::ptrdiff_t(off + size));
  }
  return out;
}

// `file` with its sections replaced by `sections` (same count and tags), laid out back to back
// and resealed.
inline std::vector<uint8_t> with_sections(std::span<const uint8_t> file, const std::vector<std::vector<uint8_t>>& sections) {
  const size_t table_end = 24 + 16 * sections.size();
  std::vector<uint8_t> b(file.begin(), file.begin() + std::ptrdiff_t(table_end));
  size_t offset = table_end;
  for (size_t s = 0; s < sections.size(); ++s) {
    put_u32(b, 24 + 16 * s + 4, uint32_t(offset));
    put_u32(b, 24 + 16 * s + 8, uint32_t(sections[s].size()));
    offset += sections[s].size();
  }
  for (const auto& s : sections) b.insert(b.end(), s.begin(), s.end());
  reseal(b);
  return b;
}

// The entropy-stage streams (version 6) that start at `pos` in `section`, one after another:
// where each starts, its coding byte and its stored size.
struct StreamAt {
  size_t offset;
  uint8_t coding;
  uint32_t size;
};
inline std::vector<StreamAt> streams_at(std::span<const uint8_t> section, size_t pos, size_t count) {
  std::vector<StreamAt> out;
  for (size_t k = 0; k < count && pos + 5 <= section.size(); ++k) {
    out.push_back({pos, section[pos], get_u32(section, pos + 1)});
    pos += 5 + out.back().size;
  }
  return out;
}

// A stream of coding 5 (the bytes as they are).
inline std::vector<uint8_t> stored_stream(std::span<const uint8_t> bytes) {
  std::vector<uint8_t> out{5, 0, 0, 0, 0};
  put_u32(out, 1, uint32_t(bytes.size()));
  out.insert(out.end(), bytes.begin(), bytes.end());
  return out;
}

}  // namespace ossify::test
