#include "entropy_stage.h"

#include <meshoptimizer.h>
#include <zstd.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <memory>

namespace ossify::detail {
namespace {

// No stream may claim to decode to more than 64 times its stored size (plus a block's slack). The
// vertex codec cannot exceed that (it spends at least 2 bits per 16 output bytes), so it bounds
// what a corrupt file can make the loader allocate; the writer skips any coding that would exceed
// it, so every file it writes passes.
bool plausible(size_t stored, size_t decoded) { return decoded <= 64 * stored + 65536; }

void append_u32(std::vector<uint8_t>& out, uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(uint8_t(v >> (8 * i)));
}

std::vector<uint8_t> vertex_codec(const void* data, size_t count, size_t element_size) {
  meshopt_encodeVertexVersion(0);  // the only version meshoptimizer 0.18 writes and every decoder reads
  std::vector<uint8_t> buf(meshopt_encodeVertexBufferBound(count, element_size));
  buf.resize(meshopt_encodeVertexBuffer(buf.data(), buf.size(), data, count, element_size));
  return buf;
}

// Byte planes of the elements (coding 4), or of their bytewise differences from the previous
// element (coding 2).
std::vector<uint8_t> to_planes(const uint8_t* data, size_t count, size_t es, bool delta) {
  std::vector<uint8_t> planes(count * es);
  for (size_t b = 0; b < es; ++b) {
    uint8_t* plane = planes.data() + b * count;
    uint8_t prev = 0;
    for (size_t i = 0; i < count; ++i) {
      const uint8_t v = data[i * es + b];
      plane[i] = delta ? uint8_t(v - prev) : v;
      prev = v;
    }
  }
  return planes;
}

void from_planes(const uint8_t* planes, size_t count, size_t es, bool delta, uint8_t* out) {
  for (size_t b = 0; b < es; ++b) {
    const uint8_t* plane = planes + b * count;
    uint8_t sum = 0;
    for (size_t i = 0; i < count; ++i) {
      sum = delta ? uint8_t(sum + plane[i]) : plane[i];
      out[i * es + b] = sum;
    }
  }
}

// Codings 6 and 7: each lane's value (signed, `lane` bytes, little-endian) as the zigzagged
// difference of `order` 1 or 2 from the previous elements, modulo 2^(8·lane).
uint32_t lane_at(const uint8_t* p, size_t lane) {
  uint32_t v = 0;
  std::memcpy(&v, p, lane);
  return v;
}
void put_lane(uint8_t* p, size_t lane, uint32_t v) { std::memcpy(p, &v, lane); }

std::vector<uint8_t> to_lane_deltas(const uint8_t* data, size_t count, size_t es, size_t lane, int order) {
  std::vector<uint8_t> codes(count * es);
  const uint32_t mask = lane == 4 ? 0xffffffffu : 0xffffu, sign = lane == 4 ? 0x80000000u : 0x8000u;
  for (size_t l = 0; l < es; l += lane) {
    uint32_t p1 = 0, p2 = 0;  // the previous two values
    for (size_t i = 0; i < count; ++i) {
      const uint32_t v = lane_at(data + i * es + l, lane);
      const uint32_t pred = order == 1 || i < 2 ? (i ? p1 : 0) : 2 * p1 - p2;
      const uint32_t d = (v - pred) & mask;
      const uint32_t z = ((d << 1) ^ ((d & sign) ? mask : 0u)) & mask;  // zigzag within the lane
      put_lane(codes.data() + i * es + l, lane, z);
      p2 = p1, p1 = v;
    }
  }
  return to_planes(codes.data(), count, es, false);
}

void from_lane_deltas(const uint8_t* planes, size_t count, size_t es, size_t lane, int order, uint8_t* out) {
  from_planes(planes, count, es, false, out);  // the codes, in place
  const uint32_t mask = lane == 4 ? 0xffffffffu : 0xffffu;
  for (size_t l = 0; l < es; l += lane) {
    uint32_t p1 = 0, p2 = 0;
    for (size_t i = 0; i < count; ++i) {
      const uint32_t z = lane_at(out + i * es + l, lane);
      const uint32_t d = (z >> 1) ^ (0u - (z & 1u));
      const uint32_t pred = order == 1 || i < 2 ? (i ? p1 : 0) : 2 * p1 - p2;
      const uint32_t v = (pred + d) & mask;
      put_lane(out + i * es + l, lane, v);
      p2 = p1, p1 = v;
    }
  }
}

struct DCtxDeleter {
  void operator()(ZSTD_DCtx* c) const { ZSTD_freeDCtx(c); }
};
struct CCtxDeleter {
  void operator()(ZSTD_CCtx* c) const { ZSTD_freeCCtx(c); }
};

}  // namespace

std::vector<uint8_t> zstd_pack(std::span<const uint8_t> data, int level) {
  thread_local std::unique_ptr<ZSTD_CCtx, CCtxDeleter> ctx(ZSTD_createCCtx());
  std::vector<uint8_t> out(ZSTD_compressBound(data.size()));
  const size_t n = ZSTD_compressCCtx(ctx.get(), out.data(), out.size(), data.data(), data.size(), level);
  if (ZSTD_isError(n)) return {};  // only on allocation failure; the caller then keeps another coding
  out.resize(n);
  return out;
}

bool zstd_unpack(std::span<const uint8_t> frame, std::span<uint8_t> out, std::string& error) {
  const unsigned long long content = ZSTD_getFrameContentSize(frame.data(), frame.size());
  if (content == ZSTD_CONTENTSIZE_ERROR || content == ZSTD_CONTENTSIZE_UNKNOWN) {
    error = "not a zstd frame with its content size";
    return false;
  }
  if (content != out.size()) {
    error = "the zstd frame holds " + std::to_string(content) + " bytes, " + std::to_string(out.size()) + " expected";
    return false;
  }
  if (ZSTD_findFrameCompressedSize(frame.data(), frame.size()) != frame.size()) {
    error = "the zstd frame does not end where the stream does";
    return false;
  }
  thread_local std::unique_ptr<ZSTD_DCtx, DCtxDeleter> ctx(ZSTD_createDCtx());
  if (!ctx) {
    error = "out of memory for the zstd decoder";
    return false;
  }
  const size_t n = ZSTD_decompressDCtx(ctx.get(), out.data(), out.size(), frame.data(), frame.size());
  if (ZSTD_isError(n) || n != out.size()) {
    error = std::string("zstd rejected the frame: ") + (ZSTD_isError(n) ? ZSTD_getErrorName(n) : "short output");
    return false;
  }
  return true;
}

size_t put_stream(std::vector<uint8_t>& out, const void* data, size_t count, size_t element_size, int level,
                  size_t lane_bytes) {
  const auto* bytes = static_cast<const uint8_t*>(data);
  const size_t S = count * element_size;
  const bool codec = element_size % 4 == 0 && element_size <= 256;
  const std::vector<uint8_t> vc = codec ? vertex_codec(data, count, element_size) : std::vector<uint8_t>();
  uint8_t best_coding = codec ? kCodingVertexCodec : kCodingStored;
  std::vector<uint8_t> best = codec ? vc : std::vector<uint8_t>(bytes, bytes + S);
  const size_t without_stage = 5 + best.size();
  // Each zstd coding's input, and its size at the search level. Above that level only the two
  // smallest there are compressed again: zstd's higher levels shrink every coding by about the same
  // share, and they cost most of a file's write time.
  struct Candidate {
    uint8_t coding;
    std::vector<uint8_t> input;
    size_t decoded;
    std::vector<uint8_t> packed;
  };
  std::vector<Candidate> candidates;
  if (S > 0) {
    if (codec) candidates.push_back({kCodingVertexCodecZstd, vc, vc.size(), {}});
    candidates.push_back({kCodingDeltaPlanesZstd, to_planes(bytes, count, element_size, true), S, {}});
    candidates.push_back({kCodingRawZstd, std::vector<uint8_t>(bytes, bytes + S), S, {}});
    if (element_size > 1) candidates.push_back({kCodingPlanesZstd, to_planes(bytes, count, element_size, false), S, {}});
    if ((lane_bytes == 2 || lane_bytes == 4) && element_size % lane_bytes == 0)
      for (int order : {1, 2})
        candidates.push_back({uint8_t(order == 1 ? kCodingLaneDelta : kCodingLaneDelta2),
                              to_lane_deltas(bytes, count, element_size, lane_bytes, order), S, {}});
  }
  const int first_level = std::min(level, kSearchZstdLevel);
  for (Candidate& c : candidates) c.packed = zstd_pack(c.input, first_level);
  auto size_of = [](const Candidate& c) { return c.packed.empty() ? SIZE_MAX : c.packed.size(); };
  if (level > first_level && !candidates.empty()) {
    std::sort(candidates.begin(), candidates.end(), [&](const Candidate& a, const Candidate& b) { return size_of(a) < size_of(b); });
    for (size_t n = 0; n < std::min<size_t>(2, candidates.size()); ++n) {
      std::vector<uint8_t> finer = zstd_pack(candidates[n].input, level);
      if (!finer.empty() && finer.size() < size_of(candidates[n])) candidates[n].packed = std::move(finer);
    }
  }
  for (Candidate& c : candidates)
    if (!c.packed.empty() && c.packed.size() < best.size() && plausible(c.packed.size(), c.decoded))
      best_coding = c.coding, best = std::move(c.packed);
  out.push_back(best_coding);
  append_u32(out, uint32_t(best.size()));
  out.insert(out.end(), best.begin(), best.end());
  return without_stage;
}

bool check_stream(std::span<const uint8_t> in, size_t pos, size_t count, size_t element_size, const char* what,
                  std::string& error) {
  if (pos > in.size() || in.size() - pos < 5) {
    error = std::string(what) + ": truncated stream header";
    return false;
  }
  uint32_t n;
  std::memcpy(&n, in.data() + pos + 1, 4);
  if (n > in.size() - pos - 5) {
    error = std::string(what) + ": truncated stream";
    return false;
  }
  if (element_size == 0 || count > (size_t(1) << 40) / element_size || !plausible(n, count * element_size)) {
    error = std::string(what) + ": " + std::to_string(n) + " bytes cannot hold " + std::to_string(count) + " elements";
    return false;
  }
  return true;
}

bool get_stream(std::span<const uint8_t> in, size_t& pos, std::span<uint8_t> out, size_t count, size_t element_size,
                const char* what, std::vector<uint8_t>& scratch, std::string& error, size_t lane_bytes) {
  auto fail = [&](const std::string& why) {
    error = std::string(what) + ": " + why;
    return false;
  };
  if (pos > in.size() || in.size() - pos < 5) return fail("truncated stream header");
  const uint8_t coding = in[pos];
  uint32_t n;
  std::memcpy(&n, in.data() + pos + 1, 4);  // little-endian hosts only, as the rest of the format
  pos += 5;
  if (n > in.size() - pos) return fail("truncated stream");
  const std::span<const uint8_t> stored = in.subspan(pos, n);
  pos += n;
  const size_t S = count * element_size;
  if (coding >= kCodingCount) return fail("unknown stream coding " + std::to_string(coding));
  if (element_size == 0 || count > (size_t(1) << 40) / element_size || out.size() != S || !plausible(n, S))
    return fail(std::to_string(n) + " bytes cannot hold " + std::to_string(count) + " elements");
  std::string why;
  switch (coding) {
    case kCodingStored:
      if (n != S) return fail("a stored stream of " + std::to_string(n) + " bytes, " + std::to_string(S) + " expected");
      if (S > 0) std::memcpy(out.data(), stored.data(), S);
      return true;
    case kCodingVertexCodec:
      if (element_size % 4 != 0 || element_size > 256) return fail("the vertex codec cannot hold these elements");
      if (meshopt_decodeVertexBuffer(out.data(), count, element_size, stored.data(), stored.size()) != 0)
        return fail("the vertex codec rejected the data");
      return true;
    case kCodingVertexCodecZstd: {
      if (element_size % 4 != 0 || element_size > 256) return fail("the vertex codec cannot hold these elements");
      const unsigned long long m = ZSTD_getFrameContentSize(stored.data(), stored.size());
      if (m == ZSTD_CONTENTSIZE_ERROR || m == ZSTD_CONTENTSIZE_UNKNOWN) return fail("not a zstd frame with its content size");
      if (!plausible(n, size_t(m)) || !plausible(size_t(m), S)) return fail("the zstd frame claims an implausible size");
      scratch.resize(size_t(m));
      if (!zstd_unpack(stored, scratch, why)) return fail(why);
      if (meshopt_decodeVertexBuffer(out.data(), count, element_size, scratch.data(), scratch.size()) != 0)
        return fail("the vertex codec rejected the data");
      return true;
    }
    case kCodingRawZstd:
      if (!zstd_unpack(stored, out, why)) return fail(why);
      return true;
    case kCodingLaneDelta:
    case kCodingLaneDelta2:
      if (!((lane_bytes == 2 || lane_bytes == 4) && element_size % lane_bytes == 0))
        return fail("coding " + std::to_string(coding) + " is for tracks of int16 or int32 lanes");
      scratch.resize(S);
      if (!zstd_unpack(stored, scratch, why)) return fail(why);
      from_lane_deltas(scratch.data(), count, element_size, lane_bytes, coding == kCodingLaneDelta ? 1 : 2, out.data());
      return true;
    default:  // the two plane codings
      scratch.resize(S);
      if (!zstd_unpack(stored, scratch, why)) return fail(why);
      from_planes(scratch.data(), count, element_size, coding == kCodingDeltaPlanesZstd, out.data());
      return true;
  }
}

}  // namespace ossify::detail
