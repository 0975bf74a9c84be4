#include "ossify/formats/source_link.h"

#include <filesystem>
#include <fstream>

#include "ossify/formats/crc32.h"

namespace ossify {

Status fingerprint_file(const std::string& path, uint64_t& bytes, uint32_t& crc) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error{path + ": cannot be read"};
  std::vector<uint8_t> chunk(1 << 16);
  bytes = 0;
  crc = 0;
  while (in) {
    in.read(reinterpret_cast<char*>(chunk.data()), std::streamsize(chunk.size()));
    const size_t n = size_t(in.gcount());
    if (n == 0) break;
    crc = crc32(std::span<const uint8_t>(chunk.data(), n), crc);
    bytes += n;
  }
  if (in.bad()) return Error{path + ": read failed"};
  return {};
}

Status stamp_source(SourceLink& link, const std::string& path) {
  std::error_code ec;
  std::filesystem::path p = std::filesystem::absolute(path, ec);
  if (ec) return Error{path + ": " + ec.message()};
  link.path = p.lexically_normal().string();
  return fingerprint_file(link.path, link.file_bytes, link.file_crc32);
}

Status check_source_link(const SourceLink& link, size_t rig_vertices) {
  const size_t S = link.source_vertex_count(rig_vertices);
  uint64_t sum = 0;
  for (const SourcePart& p : link.parts) sum += p.vertex_count;
  if (sum != S)
    return Error{"the source's parts hold " + std::to_string(sum) + " vertices, not " + std::to_string(S)};
  for (uint32_t i : link.vertices)
    if (i >= rig_vertices)
      return Error{"a source vertex maps to rig vertex " + std::to_string(i) + " of " + std::to_string(rig_vertices)};
  return {};
}

Status source_unchanged(const SourceLink& link) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(link.path, ec)) return Error{link.path + ": the rig's source is no longer there"};
  uint64_t bytes = 0;
  uint32_t crc = 0;
  if (Status st = fingerprint_file(link.path, bytes, crc); !st) return st;
  if (bytes != link.file_bytes || crc != link.file_crc32)
    return Error{link.path + ": the rig's source has changed since it was encoded (" + std::to_string(bytes) +
                 " bytes, CRC-32 " + std::to_string(crc) + "; it was " + std::to_string(link.file_bytes) + " bytes, CRC-32 " +
                 std::to_string(link.file_crc32) + ")"};
  return {};
}

}  // namespace ossify
