// The rig file's entropy stage (format version 6; docs/rig_file.md): how one stream of fixed-size
// elements is stored, chosen per stream by the writer as the smallest of a few codings, and read
// back by the loader with every size checked. Private to ossify_rig.
//
// A stored stream is [u8 coding][u32 n][n bytes]. The codings of `count` elements of
// `element_size` bytes (count · element_size = the stream's plain size, S):
//   0  meshoptimizer's vertex codec v0, as versions 1 to 5 stored every stream;
//   1  the vertex codec, then one zstd frame over its output;
//   2  one zstd frame over the byte planes (byte b of every element, then byte b + 1, ...) of the
//      elements' bytewise differences from the previous element (the vertex codec's own
//      transform, without its bit packing), S bytes when decompressed;
//   3  one zstd frame over the elements as they are (S bytes): for streams with repeats that a
//      match finder sees and a per-byte predictor does not, such as bone index sets;
//   4  one zstd frame over the byte planes without differences (S bytes): for values that are
//      residuals of a prediction already;
//   5  the S bytes as they are, for what nothing above makes smaller.
// The vertex codec takes elements of a multiple of 4 bytes only; other streams skip codings 0 and 1.
// zstd (Debian libzstd-dev) is the general-purpose compressor that meshoptimizer's documentation
// means its codecs to be followed by; it decodes at over 1 GB/s, so the stage costs loading little.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace ossify::detail {

enum StreamCoding : uint8_t {
  kCodingVertexCodec = 0,
  kCodingVertexCodecZstd = 1,
  kCodingDeltaPlanesZstd = 2,
  kCodingRawZstd = 3,
  kCodingPlanesZstd = 4,
  kCodingStored = 5,
  kCodingLaneDelta = 6,
  kCodingLaneDelta2 = 7,
  kCodingCount = 8
};

// zstd levels: the writer's search compares files at kSearchZstdLevel and writes the one it keeps
// at kFinalZstdLevel (the stage is lossless, so the choice of level never changes what loads).
inline constexpr int kSearchZstdLevel = 3;
inline constexpr int kFinalZstdLevel = 19;

// One zstd frame of `data` at `level`.
std::vector<uint8_t> zstd_pack(std::span<const uint8_t> data, int level);

// Decompresses one whole zstd frame `frame` into exactly `out.size()` bytes. False, with `error`
// set, when the frame is malformed, states another content size, or does not end where `frame`
// ends. Never writes past `out`.
bool zstd_unpack(std::span<const uint8_t> frame, std::span<uint8_t> out, std::string& error);

// Appends the smallest coding of `count` elements of `element_size` bytes (1..256) to `out`: every
// coding at kSearchZstdLevel (or `level`, when lower), then the two smallest there again at
// `level`. Returns the bytes the stream would take without the entropy stage (coding 0 where
// the vertex codec applies, else coding 5; 5 bytes of header included) for reports.
// `lane_bytes` (2 or 4, dividing element_size) allows codings 6 and 7; 0 leaves them out.
size_t put_stream(std::vector<uint8_t>& out, const void* data, size_t count, size_t element_size, int level,
                  size_t lane_bytes = 0);

// Checks the header of the stream at `pos` before anything is allocated for it: false, with
// `error` naming `what`, when it is truncated or claims to decode to more than 64 times its
// stored size plus 64 KiB (no coding the writer picks does; this bounds what a corrupt file can
// make a loader allocate).
bool check_stream(std::span<const uint8_t> in, size_t pos, size_t count, size_t element_size, const char* what,
                  std::string& error);

// Reads one stream written by put_stream from `in` at `pos` (advanced past it) into `out`
// (count · element_size bytes). `scratch` is reused between calls. False, with `error` naming
// `what`, when it is truncated, of an unknown coding, or does not decode to exactly that size.
// `lane_bytes` must be what the writer was given: codings 6 and 7 are refused without it.
bool get_stream(std::span<const uint8_t> in, size_t& pos, std::span<uint8_t> out, size_t count, size_t element_size,
                const char* what, std::vector<uint8_t>& scratch, std::string& error, size_t lane_bytes = 0);

}  // namespace ossify::detail
