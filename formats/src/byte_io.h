// Little helpers for explicit-endian binary I/O (private to ossify_io and ossify_rig).
#pragma once

#include <bit>
#include <cstdint>
#include <cstring>
#include <string>

namespace ossify::detail {

inline uint32_t bswap32(uint32_t v) {
  return (v >> 24) | ((v >> 8) & 0xff00u) | ((v << 8) & 0xff0000u) | (v << 24);
}

template <bool BigEndian>
inline uint32_t load_u32(const unsigned char* p) {
  uint32_t v;
  std::memcpy(&v, p, 4);
  if constexpr ((std::endian::native == std::endian::big) != BigEndian) v = bswap32(v);
  return v;
}
template <bool BigEndian>
inline float load_f32(const unsigned char* p) { return std::bit_cast<float>(load_u32<BigEndian>(p)); }

template <bool BigEndian>
inline void append_u32(std::string& out, uint32_t v) {
  if constexpr ((std::endian::native == std::endian::big) != BigEndian) v = bswap32(v);
  out.append(reinterpret_cast<const char*>(&v), 4);
}
template <bool BigEndian>
inline void append_f32(std::string& out, float f) { append_u32<BigEndian>(out, std::bit_cast<uint32_t>(f)); }

}  // namespace ossify::detail
