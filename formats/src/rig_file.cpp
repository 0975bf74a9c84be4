#include "ossify/formats/rig_file.h"

#include <meshoptimizer.h>
#include <zstd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <map>
#include <numeric>
#include <optional>
#include <tuple>
#include <type_traits>
#include <unordered_map>

#include "entropy_stage.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/crc32.h"
#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/rig_pose.h"
#include "ossify/formats/rig_reconstruction.h"
#include "ossify/formats/track_precision.h"

namespace ossify {
namespace {

constexpr char kMagic[4] = {'O', 'S', 'S', 'R'};
constexpr size_t kHeaderBytes = 24;
constexpr size_t kTableEntryBytes = 16;
constexpr uint32_t kFlagLossless = 1u << 0;
constexpr uint32_t kFlagFrameMajor = 1u << 1;
constexpr uint32_t kKnownFlags = kFlagLossless | kFlagFrameMajor;
// The largest per-bone translation shift a file may state (version 9); the writer's are at most 6.
constexpr uint8_t kMaxTranslationShift = 16;

// Section tags in file order. Files of versions 1 to 7 have the first six, each exactly once;
// version 8 adds SRCE (the source link).
constexpr std::array<std::array<char, 4>, 7> kTags = {{{'M', 'E', 'T', 'A'},
                                                       {'V', 'P', 'O', 'S'},
                                                       {'T', 'R', 'I', 'S'},
                                                       {'S', 'K', 'I', 'N'},
                                                       {'S', 'K', 'E', 'L'},
                                                       {'T', 'R', 'A', 'K'},
                                                       {'S', 'R', 'C', 'E'}}};
enum SectionIndex { kMeta, kVpos, kTris, kSkin, kSkel, kTrak, kSrce, kSectionCount };
// How many sections a file of `version` has.
constexpr size_t section_count(uint32_t version) { return version >= 8 ? 7 : 6; }

uint32_t tag_value(const std::array<char, 4>& t) {
  return uint32_t(uint8_t(t[0])) | uint32_t(uint8_t(t[1])) << 8 | uint32_t(uint8_t(t[2])) << 16 |
         uint32_t(uint8_t(t[3])) << 24;
}
std::string tag_text(uint32_t v) {
  std::string s;
  for (int i = 0; i < 4; ++i) {
    const char c = char((v >> (8 * i)) & 0xff);
    s += (c >= 0x20 && c < 0x7f) ? c : '?';
  }
  return s;
}

// ---- little-endian byte writer and a bounds-checked reader ----

class Writer {
 public:
  std::vector<uint8_t> bytes;
  void u8(uint8_t v) { bytes.push_back(v); }
  void u32(uint32_t v) {
    for (int i = 0; i < 4; ++i) bytes.push_back(uint8_t(v >> (8 * i)));
  }
  void u64(uint64_t v) {
    for (int i = 0; i < 8; ++i) bytes.push_back(uint8_t(v >> (8 * i)));
  }
  void i32(int32_t v) { u32(uint32_t(v)); }
  void f32(float v) { u32(std::bit_cast<uint32_t>(v)); }
  void str(const std::string& s) {
    u32(uint32_t(s.size()));
    raw(s.data(), s.size());
  }
  void raw(const void* p, size_t n) {
    const auto* b = static_cast<const uint8_t*>(p);
    bytes.insert(bytes.end(), b, b + n);
  }
};

class Reader {
 public:
  // `staged`: the file's streams went through the entropy stage (version 6 on).
  Reader(std::span<const uint8_t> b, const char* section, bool staged = false) : b_(b), section_(section), staged_(staged) {}
  bool staged() const { return staged_; }
  bool failed() const { return !error_.empty(); }
  const std::string& error() const { return error_; }
  bool at_end() const { return pos_ == b_.size(); }
  void fail(const std::string& what) {
    if (error_.empty()) error_ = std::string("section ") + section_ + ": " + what;
  }
  std::span<const uint8_t> take(size_t n, const char* what) {
    if (failed()) return {};
    if (n > b_.size() - pos_) {
      fail(std::string("truncated ") + what);
      return {};
    }
    auto s = b_.subspan(pos_, n);
    pos_ += n;
    return s;
  }
  uint8_t u8(const char* what) {
    auto s = take(1, what);
    return s.empty() ? 0 : s[0];
  }
  uint32_t u32(const char* what) {
    auto s = take(4, what);
    if (s.empty()) return 0;
    return uint32_t(s[0]) | uint32_t(s[1]) << 8 | uint32_t(s[2]) << 16 | uint32_t(s[3]) << 24;
  }
  uint64_t u64(const char* what) {
    const uint64_t lo = u32(what);
    return lo | uint64_t(u32(what)) << 32;
  }
  int32_t i32(const char* what) { return int32_t(u32(what)); }
  float f32(const char* what) { return std::bit_cast<float>(u32(what)); }
  std::string str(const char* what) {
    const uint32_t n = u32(what);
    auto s = take(n, what);
    return std::string(s.begin(), s.end());
  }
  // detail::check_stream on the stream that starts here.
  bool check_staged_stream(size_t count, size_t element_size, const char* what) {
    if (failed()) return false;
    std::string why;
    if (!detail::check_stream(b_, pos_, count, element_size, what, why)) {
      fail(why);
      return false;
    }
    return true;
  }
  // One entropy-stage stream (detail::get_stream) into `out`.
  bool staged_stream(std::span<uint8_t> out, size_t count, size_t element_size, const char* what,
                     std::vector<uint8_t>& scratch, size_t lane_bytes = 0) {
    if (failed()) return false;
    std::string why;
    if (!detail::get_stream(b_, pos_, out, count, element_size, what, scratch, why, lane_bytes)) {
      fail(why);
      return false;
    }
    return true;
  }

 private:
  std::span<const uint8_t> b_;
  size_t pos_ = 0;
  const char* section_;
  bool staged_ = false;
  std::string error_;
};

// ---- meshoptimizer streams, each prefixed by its encoded size ----

// What the section writers share: the zstd level of the entropy stage (version 6), and a tally of
// the bytes each section would take without it (every stream as the vertex codec alone), for
// reports.
struct StreamSink {
  int level = detail::kFinalZstdLevel;
  size_t without_stage = 0;
};

// The vertex codec spends at least 2 bits per 16 bytes of output, so a stream can never decode to
// more than 64 times its size (plus a block's slack); anything claiming more is corrupt, and is
// refused before any allocation.
bool plausible_expansion(size_t encoded, size_t count, size_t element_size) {
  return count <= (size_t(1) << 40) / element_size && count * element_size <= 64 * encoded + 65536;
}

// One stream through the entropy stage (detail::put_stream); `sink.without_stage` grows by the
// bytes it would take as the vertex codec alone.
void put_stream(Writer& w, StreamSink& sink, const void* data, size_t count, size_t element_size, size_t lane_bytes = 0) {
  sink.without_stage += detail::put_stream(w.bytes, data, count, element_size, sink.level, lane_bytes);
}

std::vector<uint8_t>& stage_scratch() {
  thread_local std::vector<uint8_t> s;
  return s;
}

// `lane_bytes`: the stream's elements are int16 (2) or int32 (4) lanes, as the tracks are.
template <class T>
bool get_vertex_stream(Reader& r, std::vector<T>& out, size_t count, size_t element_size, const char* what,
                       size_t lane_bytes = 0) {
  if (r.staged()) {
    if (!r.check_staged_stream(count, element_size, what)) return false;
    out.resize(count * element_size / sizeof(T));
    return r.staged_stream(std::span(reinterpret_cast<uint8_t*>(out.data()), count * element_size), count, element_size,
                           what, stage_scratch(), lane_bytes);
  }
  const uint32_t n = r.u32(what);
  auto s = r.take(n, what);
  if (r.failed()) return false;
  if (!plausible_expansion(n, count, element_size)) {
    r.fail(std::string(what) + ": " + std::to_string(n) + " bytes cannot hold " + std::to_string(count) + " elements");
    return false;
  }
  out.resize(count * element_size / sizeof(T));  // every byte is overwritten by the decoder
  if (meshopt_decodeVertexBuffer(out.data(), count, element_size, s.data(), s.size()) != 0) {
    r.fail(std::string(what) + ": the vertex codec rejected the data");
    return false;
  }
  return true;
}

// ---- quantization helpers ----

struct PositionGrid {
  float origin[3] = {0, 0, 0};
  float step = 1;
  int bits = 1;
};

PositionGrid position_grid(std::span<const float> positions, double tolerance) {
  PositionGrid g;
  float lo[3] = {std::numeric_limits<float>::max(), std::numeric_limits<float>::max(), std::numeric_limits<float>::max()};
  float hi[3] = {-lo[0], -lo[1], -lo[2]};
  for (size_t i = 0; i + 2 < positions.size(); i += 3)
    for (int c = 0; c < 3; ++c) lo[c] = std::min(lo[c], positions[i + size_t(c)]), hi[c] = std::max(hi[c], positions[i + size_t(c)]);
  double extent = 0;
  for (int c = 0; c < 3; ++c) g.origin[c] = lo[c], extent = std::max(extent, double(hi[c]) - lo[c]);
  const double diag = bounding_box_diagonal(positions);
  double step = 2 * tolerance * diag;
  if (!(step > 0)) step = extent > 0 ? extent / 65535 : 1.0;
  int bits = 1;
  while (bits < 16 && extent / step > double((1u << bits) - 1)) ++bits;
  if (extent / step > double((1u << bits) - 1)) step = extent / 65535;
  g.step = float(step);
  // Float rounding of the step must not push the top of the box past the grid.
  while (double(g.step) * ((1u << bits) - 1) < extent) g.step = std::nextafter(g.step, std::numeric_limits<float>::max());
  g.bits = bits;
  return g;
}

float dequantize_position(const PositionGrid& g, int c, uint16_t q) { return g.origin[c] + float(q) * g.step; }

// unorm16 of a weight stored as q / (2^bits − 1), rounded to nearest.
uint32_t weight_unorm16(uint32_t q, uint32_t max_q) { return uint32_t((uint64_t(q) * 65535 * 2 + max_q) / (2 * uint64_t(max_q))); }

// Insertion sort of the first n (<= 4) entries; std::sort trips GCC 12's -Warray-bounds here.
template <class T>
void sort_small(std::array<T, 4>& a, int n) {
  for (int i = 1; i < n; ++i)
    for (int k = i; k > 0 && a[size_t(k)] < a[size_t(k - 1)]; --k) std::swap(a[size_t(k)], a[size_t(k - 1)]);
}

float decode_quat_component(int16_t v) { return float(v) / 32767.0f; }

void normalize4(float* q) {
  const float n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (n > 0)
    for (int c = 0; c < 4; ++c) q[c] /= n;
  else
    q[0] = q[1] = q[2] = 0, q[3] = 1;
}

bool finite_all(std::span<const float> v) {
  // An all-ones exponent marks inf and NaN; an integer OR-reduction vectorises, a float one cannot.
  uint32_t bad = 0;
  for (float x : v) bad |= uint32_t((std::bit_cast<uint32_t>(x) & 0x7f800000u) == 0x7f800000u);
  return bad == 0;
}

struct Meta {
  uint32_t version = 0;
  uint32_t flags = 0;
  uint32_t V = 0, T = 0, J = 0, F = 0;
  float fps = 0;
  PositionGrid grid;
  int rotation_bits = 0, weight_bits = 0;
  float translation_step = 0;
  std::string source_name, encoder_settings;
  std::vector<Clip> clips;  // version 7; empty before (one clip of every frame)
  // Version 9, quantized files: each bone's rotation bits and translation shift (track_precision.h),
  // the coarsest any clip stores it at. Empty before, and in lossless files.
  std::vector<uint8_t> bone_rotation_bits, bone_translation_shifts;
};

// Version 7 ends META with the clip table: a u32 count (at least 1), then per clip its name, fps
// (f32) and frame count (u32); the clips lie back to back over the F frames.
void put_clip_table(Writer& w, const std::vector<Clip>& clips) {
  w.u32(uint32_t(clips.size()));
  for (const Clip& c : clips) {
    w.str(c.name);
    w.f32(c.fps);
    w.u32(uint32_t(c.frame_count));
  }
}

// META as parse_meta reads it (version 9). A lossless file states no quantization (zeros) and
// no per-bone table.
std::vector<uint8_t> meta_bytes(const Meta& m) {
  Writer w;
  const bool lossless = m.flags & kFlagLossless;
  w.u32(m.flags);
  w.u32(m.V), w.u32(m.T), w.u32(m.J), w.u32(m.F);
  w.f32(m.fps);
  for (float o : m.grid.origin) w.f32(lossless ? 0.0f : o);
  w.f32(lossless ? 0.0f : m.grid.step);
  w.u8(uint8_t(lossless ? 0 : m.grid.bits));
  w.u8(uint8_t(lossless ? 0 : m.rotation_bits));
  w.u8(uint8_t(lossless ? 0 : m.weight_bits));
  w.u8(0);
  w.f32(m.translation_step);
  w.str(m.source_name);
  w.str(m.encoder_settings);
  put_clip_table(w, m.clips);
  if (!lossless) {
    for (uint8_t b : m.bone_rotation_bits) w.u8(b);
    for (uint8_t b : m.bone_translation_shifts) w.u8(b);
  }
  return std::move(w.bytes);
}

// The container around `sections` (file order): header, table with checksums, the sections.
Result<std::vector<uint8_t>> assemble(const std::array<std::vector<uint8_t>, kSectionCount>& sections) {
  size_t total = kHeaderBytes + kTableEntryBytes * kSectionCount;
  for (auto& s : sections) total += s.size();
  if (total > 0xffffffffu) return Error{"the rig file would exceed 4 GiB"};
  Writer w;
  w.raw(kMagic, 4);
  w.u32(kRigFileVersion);
  w.u64(total);
  w.u32(kSectionCount);
  w.u32(0);  // header checksum, patched below
  size_t offset = kHeaderBytes + kTableEntryBytes * kSectionCount;
  for (size_t s = 0; s < kSectionCount; ++s) {
    w.u32(tag_value(kTags[s]));
    w.u32(uint32_t(offset));
    w.u32(uint32_t(sections[s].size()));
    w.u32(crc32(sections[s]));
    offset += sections[s].size();
  }
  uint32_t crc = crc32(std::span(w.bytes).subspan(0, 20));
  crc = crc32(std::span(w.bytes).subspan(kHeaderBytes), crc);
  for (int i = 0; i < 4; ++i) w.bytes[20 + size_t(i)] = uint8_t(crc >> (8 * i));
  for (auto& s : sections) w.raw(s.data(), s.size());
  return std::move(w.bytes);
}

struct Parsed {
  uint32_t version = 0;
  std::array<std::span<const uint8_t>, kSectionCount> sections;
  Meta meta;
};

Status parse_meta(std::span<const uint8_t> bytes, Meta& m) {
  Reader r(bytes, "META");
  m.flags = r.u32("flags");
  m.V = r.u32("vertex count");
  m.T = r.u32("triangle count");
  m.J = r.u32("bone count");
  m.F = r.u32("frame count");
  m.fps = r.f32("fps");
  for (int c = 0; c < 3; ++c) m.grid.origin[c] = r.f32("position origin");
  m.grid.step = r.f32("position step");
  m.grid.bits = r.u8("position bits");
  m.rotation_bits = r.u8("rotation bits");
  m.weight_bits = r.u8("weight bits");
  const uint8_t reserved = r.u8("reserved byte");
  m.translation_step = r.f32("translation step");
  m.source_name = r.str("source name");
  m.encoder_settings = r.str("encoder settings");
  if (m.version >= 7) {
    const uint32_t count = r.u32("clip count");
    if (r.failed()) return Error{r.error()};
    if (count == 0) return Error{"section META: no clips"};
    if (count > bytes.size()) return Error{"section META: " + std::to_string(count) + " clips cannot fit"};
    m.clips.resize(count);
    size_t first = 0;
    for (Clip& c : m.clips) {
      c.name = r.str("clip name");
      c.fps = r.f32("clip fps");
      c.frame_count = r.u32("clip frame count");
      c.first_frame = first;
      first += c.frame_count;
    }
  }
  if (m.version >= 9 && !(m.flags & kFlagLossless)) {
    if (r.failed()) return Error{r.error()};
    if (size_t(m.J) > bytes.size()) return Error{"section META: " + std::to_string(m.J) + " bones' precision cannot fit"};
    m.bone_rotation_bits.resize(m.J);
    m.bone_translation_shifts.resize(m.J);
    for (uint8_t& b : m.bone_rotation_bits) b = r.u8("a bone's rotation bits");
    for (uint8_t& b : m.bone_translation_shifts) b = r.u8("a bone's translation shift");
  }
  if (r.failed()) return Error{r.error()};
  if (!r.at_end()) return Error{"section META: unexpected bytes after the clip table"};
  if (Status st = check_clips(m.clips, m.F); !st) return Error{"section META: " + st.message()};
  if (!m.clips.empty() && m.clips[0].fps != m.fps) return Error{"section META: the first clip's fps is not the file's"};
  if (m.flags & ~kKnownFlags) return Error{"section META: unknown flags " + std::to_string(m.flags)};
  if (reserved != 0) return Error{"section META: reserved byte is not zero"};
  if (m.V == 0 || m.T == 0 || m.J == 0 || m.F == 0)
    return Error{"section META: a rig needs at least one vertex, triangle, bone and frame"};
  if (m.J > 65535) return Error{"section META: more than 65535 bones"};
  if (!(std::isfinite(m.fps) && m.fps > 0)) return Error{"section META: fps is not a positive number"};
  if (!(m.flags & kFlagLossless)) {
    if (m.grid.bits < 1 || m.grid.bits > 16) return Error{"section META: position bits outside 1..16"};
    if (!(std::isfinite(m.grid.step) && m.grid.step > 0) || !finite_all(m.grid.origin))
      return Error{"section META: bad position grid"};
    if (m.rotation_bits < 4 || m.rotation_bits > 16) return Error{"section META: rotation bits outside 4..16"};
    if (m.weight_bits < 1 || m.weight_bits > 16) return Error{"section META: weight bits outside 1..16"};
    if (!(std::isfinite(m.translation_step) && m.translation_step > 0))
      return Error{"section META: translation step is not a positive number"};
    for (size_t j = 0; j < m.bone_rotation_bits.size(); ++j) {
      if (m.bone_rotation_bits[j] < 4 || m.bone_rotation_bits[j] > m.rotation_bits)
        return Error{"section META: bone " + std::to_string(j) + "'s rotation bits outside 4.." + std::to_string(m.rotation_bits)};
      if (m.bone_translation_shifts[j] > kMaxTranslationShift)
        return Error{"section META: bone " + std::to_string(j) + "'s translation shift above " + std::to_string(kMaxTranslationShift)};
    }
  }
  return {};
}

Result<Parsed> parse_container(std::span<const uint8_t> b) {
  Parsed p;
  auto u32_at = [&](size_t o) {
    return uint32_t(b[o]) | uint32_t(b[o + 1]) << 8 | uint32_t(b[o + 2]) << 16 | uint32_t(b[o + 3]) << 24;
  };
  if (b.size() < kHeaderBytes)
    return Error{"truncated: " + std::to_string(b.size()) + " bytes, shorter than the 24-byte header"};
  if (std::memcmp(b.data(), kMagic, 4) != 0) return Error{"not an Ossify rig file (the magic tag is not OSSR)"};
  p.version = u32_at(4);
  if (p.version < kRigFileOldestVersion || p.version > kRigFileVersion)
    return Error{"unsupported format version " + std::to_string(p.version) + " (this build reads " +
                 std::to_string(kRigFileOldestVersion) + ".." + std::to_string(kRigFileVersion) + ")"};
  const uint64_t file_size = uint64_t(u32_at(8)) | uint64_t(u32_at(12)) << 32;
  if (file_size > b.size())
    return Error{"truncated: the header says " + std::to_string(file_size) + " bytes, the file has " +
                 std::to_string(b.size())};
  if (file_size < b.size())
    return Error{"trailing data: the header says " + std::to_string(file_size) + " bytes, the file has " +
                 std::to_string(b.size())};
  const uint32_t count = u32_at(16);
  if (count != section_count(p.version))
    return Error{"bad section count " + std::to_string(count) + " (version " + std::to_string(p.version) + " has " +
                 std::to_string(section_count(p.version)) + ")"};
  const size_t table_end = kHeaderBytes + kTableEntryBytes * count;
  if (table_end > b.size()) return Error{"truncated section table"};
  uint32_t crc = crc32(b.subspan(0, 20));
  crc = crc32(b.subspan(kHeaderBytes, table_end - kHeaderBytes), crc);
  if (crc != u32_at(20)) return Error{"header checksum mismatch (the header or section table is corrupt)"};
  size_t expected_offset = table_end;
  for (uint32_t s = 0; s < count; ++s) {
    const size_t e = kHeaderBytes + kTableEntryBytes * s;
    const uint32_t tag = u32_at(e), offset = u32_at(e + 4), size = u32_at(e + 8), sum = u32_at(e + 12);
    if (tag != tag_value(kTags[s]))
      return Error{"section " + std::to_string(s) + " is '" + tag_text(tag) + "', expected '" +
                   tag_text(tag_value(kTags[s])) + "'"};
    if (offset != expected_offset) return Error{"section " + tag_text(tag) + " is not where the table says"};
    if (size > b.size() - offset) return Error{"section " + tag_text(tag) + " runs past the end of the file"};
    auto bytes = b.subspan(offset, size);
    if (crc32(bytes) != sum) return Error{"section " + tag_text(tag) + " checksum mismatch (the section is corrupt)"};
    p.sections[s] = bytes;
    expected_offset = size_t(offset) + size;
  }
  if (expected_offset != b.size()) return Error{"trailing data after the last section"};
  p.meta.version = p.version;
  if (Status st = parse_meta(p.sections[kMeta], p.meta); !st) return Error{st.message()};
  return p;
}

// ---- rest positions in traversal order with parallelogram prediction (format version 2) ----

// Visits every vertex once: first in order of first appearance in `tris` (as the decoder sees
// them), then the vertices no triangle uses, in index order. For each it predicts the quantized
// position from vertices already visited: the parallelogram a + b − c across the edge (a, b) of
// the nearest of the last 16 triangles (a, b, c) that shares it, else the edge's midpoint, else a visited
// neighbour, else the last visited vertex. visit(x, pred, from) must leave q[x] set (the decoder
// decodes it there); `from` names the visited vertices the prediction came from: (a, b, c), (a, b,
// kNoVertex), (neighbour, kNoVertex, kNoVertex) or (last, kNoVertex, kNoVertex), or all kNoVertex
// for the very first. Writer and loader run this very function, so they agree on every prediction.
constexpr size_t kPredictionWindow = 16;  // triangles searched back for the shared edge
constexpr uint32_t kNoVertex = 0xffffffffu;

template <class Visit>
void traverse_predict(std::span<const uint32_t> tris, size_t V, std::vector<int32_t>& q_vec, std::vector<uint8_t>& seen_vec,
                      Visit&& visit) {
  seen_vec.assign(V, 0);
  // Raw pointers: stores through uint8_t may alias anything, so the vectors' own pointers would
  // otherwise be reloaded on every access.
  uint8_t* const seen = seen_vec.data();
  const int32_t* const q = q_vec.data();
  const uint32_t* const tp = tris.data();
  int64_t last = -1;
  auto visit_one = [&](uint32_t x, const int32_t pred[3], const uint32_t from[3]) {
    visit(x, pred, from);
    seen[x] = 1;
    last = x;
  };
  for (size_t t = 0; t + 2 < tris.size(); t += 3) {
    const uint32_t v[3] = {tp[t], tp[t + 1], tp[t + 2]};
    if (seen[v[0]] & seen[v[1]] & seen[v[2]]) continue;
    for (int k = 0; k < 3; ++k) {
      const uint32_t x = v[k];
      if (seen[x]) continue;
      const uint32_t a = v[(k + 1) % 3], b = v[(k + 2) % 3];
      int32_t pred[3] = {0, 0, 0};
      uint32_t from[3] = {kNoVertex, kNoVertex, kNoVertex};
      if (seen[a] && seen[b]) {
        from[0] = a, from[1] = b;
        // Earlier triangles are wholly visited, so their third vertex is known. In strip order
        // the neighbour across (a, b) is nearly always among the last few triangles.
        bool done = false;
        for (size_t back = 1; back <= kPredictionWindow && back * 3 <= t; ++back) {
          const uint32_t* w = tp + t - 3 * back;
          const bool has_a = w[0] == a || w[1] == a || w[2] == a, has_b = w[0] == b || w[1] == b || w[2] == b;
          if (!(has_a && has_b)) continue;
          const uint32_t c = w[0] != a && w[0] != b ? w[0] : w[1] != a && w[1] != b ? w[1] : w[2];
          from[2] = c;
          for (int d = 0; d < 3; ++d) pred[d] = q[3 * a + size_t(d)] + q[3 * b + size_t(d)] - q[3 * c + size_t(d)];
          done = true;
          break;
        }
        if (!done)
          for (int d = 0; d < 3; ++d) pred[d] = (q[3 * a + size_t(d)] + q[3 * b + size_t(d)]) / 2;
      } else if (seen[a] || seen[b]) {
        const uint32_t n = seen[a] ? a : b;
        from[0] = n;
        for (int d = 0; d < 3; ++d) pred[d] = q[3 * n + size_t(d)];
      } else if (last >= 0) {
        from[0] = uint32_t(last);
        for (int d = 0; d < 3; ++d) pred[d] = q[3 * size_t(last) + size_t(d)];
      }
      visit_one(x, pred, from);
    }
  }
  for (uint32_t x = 0; x < V; ++x) {
    if (seen[x]) continue;
    int32_t pred[3] = {0, 0, 0};
    const uint32_t from[3] = {last >= 0 ? uint32_t(last) : kNoVertex, kNoVertex, kNoVertex};
    if (last >= 0)
      for (int d = 0; d < 3; ++d) pred[d] = q[3 * size_t(last) + size_t(d)];
    visit_one(x, pred, from);
  }
}

// Records, in visiting order, each vertex and the visiting slots (indices into that order) of the
// vertices its prediction came from, kNoVertex where there is none. `slot_of` is scratch (V).
struct TraversalRecorder {
  uint32_t* order;
  uint32_t* from;    // 3 per slot
  uint32_t* slot_of;
  uint32_t next = 0;
  void operator()(uint32_t x, const uint32_t f[3]) {
    order[next] = x;
    for (int k = 0; k < 3; ++k) from[3 * next + uint32_t(k)] = f[k] == kNoVertex ? kNoVertex : slot_of[f[k]];
    slot_of[x] = next++;
  }
};

// The vertices in traverse_predict's visiting order, and TraversalRecorder's `from` slots.
void traversal_order(std::span<const uint32_t> tris, size_t V, std::vector<uint32_t>& order, std::vector<uint32_t>& from,
                     std::vector<uint32_t>& slot_of, std::vector<int32_t>& q, std::vector<uint8_t>& seen) {
  order.resize(V);
  from.resize(3 * V);
  slot_of.resize(V);
  q.assign(3 * V, 0);
  TraversalRecorder record{order.data(), from.data(), slot_of.data()};
  traverse_predict(tris, V, q, seen, [&](uint32_t x, const int32_t*, const uint32_t f[3]) { record(x, f); });
}

uint16_t zigzag16(int32_t d) {
  const int16_t s = int16_t(uint16_t(uint32_t(d)));  // the difference modulo 2^16
  return uint16_t((uint16_t(s) << 1) ^ uint16_t(s >> 15));
}
int32_t unzigzag16(uint16_t z) { return int32_t(int16_t(uint16_t((z >> 1) ^ uint16_t(-(z & 1))))); }

// The vertex codec stores each byte as its difference from the previous vertex's. On residuals,
// which are already differences from a prediction, that differences them again: two independent
// small values differ by about twice as much, one bit more per byte. Version 4 therefore stores
// running sums of the residuals' low bytes (as signed bytes) and of their high bytes, so the
// codec's own difference gives back each residual (horse-gallop at 30 bones, 11 bits: VPOS
// 21,578 -> 17,016 B). `lanes` holds V x 4 uint16 (x, y, z, 0): mode 1's zigzagged residuals on
// input, the sums on output; the sums' bytes lie in memory as the codec reads them.
void running_byte_sums(std::span<uint16_t> lanes) {
  uint8_t low[3] = {0, 0, 0}, high[3] = {0, 0, 0};
  for (size_t n = 0; n + 3 < lanes.size(); n += 4)
    for (size_t d = 0; d < 3; ++d) {
      const uint16_t r = uint16_t(unzigzag16(lanes[n + d]));  // the residual modulo 2^16
      const uint8_t l = uint8_t(r);
      // r − (signed low byte) is a multiple of 256 modulo 2^16: its high byte is the rest.
      const uint8_t h = uint8_t(uint16_t(r - uint16_t(int16_t(int8_t(l)))) >> 8);
      low[d] = uint8_t(low[d] + l), high[d] = uint8_t(high[d] + h);
      uint8_t* out = reinterpret_cast<uint8_t*>(&lanes[n + d]);
      out[0] = low[d], out[1] = high[d];
    }
}

// The inverse of running_byte_sums for one coordinate: its residual (modulo 2^16) from the two
// bytes the codec gave back and the previous vertex's, which it then replaces. Any bytes give
// some residual, which the caller range-checks.
inline int32_t residual_from_sums(const uint8_t* sums, uint8_t& low, uint8_t& high) {
  const uint8_t l = uint8_t(sums[0] - low), h = uint8_t(sums[1] - high);
  low = sums[0], high = sums[1];
  return int32_t(int16_t(uint16_t(uint16_t(h << 8) + uint16_t(int16_t(int8_t(l))))));
}

// Version 5 predicts a vertex's stored weights (the first three of its four slots; the fourth is
// always 0) from the vertices its position prediction came from (traverse_predict's `from`) that
// carry the same bones: the parallelogram a + b − c when all three do, the mean of a and b when
// those two do, else whichever of a and b does, else the previous vertex in storage order (which
// is what the vertex codec's own difference takes). Skin weights vary smoothly over the mesh.
// `bones` and `weights` are in storage order (4 per slot), and `from` holds TraversalRecorder's
// slots, each earlier than `slot`.
template <class Bone, class Weight>
inline void predict_weights(size_t slot, const uint32_t from[3], const Bone* bones, const Weight* weights, int32_t pred[3]) {
  using Set = std::conditional_t<sizeof(Bone) == 1, uint32_t, uint64_t>;  // a slot's four bones at once
  auto set_of = [&](size_t t) {
    Set v;
    std::memcpy(&v, bones + 4 * t, sizeof v);
    return v;
  };
  const Set own = set_of(slot);
  auto same = [&](uint32_t t) { return t != kNoVertex && set_of(t) == own; };
  const bool a = same(from[0]), b = same(from[1]);
  // Pointers only to slots that exist: kNoVertex is not one.
  auto at = [&](uint32_t t) { return weights + 4 * size_t(t); };
  if (a && b) {
    const Weight *wa = at(from[0]), *wb = at(from[1]);
    if (same(from[2])) {
      const Weight* wc = at(from[2]);
      for (size_t d = 0; d < 3; ++d) pred[d] = int32_t(wa[d]) + int32_t(wb[d]) - int32_t(wc[d]);
    } else {
      for (size_t d = 0; d < 3; ++d) pred[d] = (int32_t(wa[d]) + int32_t(wb[d]) + 1) >> 1;
    }
  } else if (a || b) {
    const Weight* w = at(a ? from[0] : from[1]);
    for (size_t d = 0; d < 3; ++d) pred[d] = int32_t(w[d]);
  } else {
    for (size_t d = 0; d < 3; ++d) pred[d] = slot > 0 ? int32_t(weights[4 * (slot - 1) + d]) : 0;
  }
}

// ---- section encoders ----

// Version 6 (mode 4): a twin is a vertex whose quantized position equals that of an earlier
// vertex in storage order (the first such, its twin). Meshes split their vertices at UV seams
// and hard edges, so twins are common in game meshes (CesiumMan: 935 of 3,273) and absent from
// welded ones. The file stores, for each slot, 0 or its distance back to its twin, and no
// position residual for a twin; SKIN may then copy the twin's skin too. `twins` receives that
// distance per slot.
std::vector<uint8_t> encode_positions(const Rig& rig, const RigQuantization& q, const PositionGrid& g,
                                      std::span<const uint32_t> decoded_triangles, StreamSink& sink,
                                      std::vector<uint32_t>& twins) {
  Writer w;
  const size_t V = rig.vertex_count();
  twins.assign(V, 0);
  if (q.lossless) {
    w.u8(0);  // float32, index order
    put_stream(w, sink, rig.rest_positions.data(), V, 12);
    return w.bytes;
  }
  std::vector<int32_t> qi(3 * V);
  const double maxq = double((1u << g.bits) - 1);
  for (size_t n = 0; n < 3 * V; ++n) {
    const double v = std::round((double(rig.rest_positions[n]) - g.origin[n % 3]) / g.step);
    qi[n] = int32_t(std::clamp(v, 0.0, maxq));
  }
  // Residuals of the parallelogram prediction, in traversal order; zigzag keeps them small.
  std::vector<uint16_t> residuals;
  residuals.reserve(4 * V);
  std::unordered_map<uint64_t, uint32_t> first_slot;
  std::vector<uint8_t> seen;
  uint32_t slot = 0;
  traverse_predict(decoded_triangles, V, qi, seen, [&](uint32_t x, const int32_t pred[3], const uint32_t*) {
    const uint64_t key = uint64_t(qi[3 * x]) | uint64_t(qi[3 * x + 1]) << 16 | uint64_t(qi[3 * x + 2]) << 32;
    const auto [it, fresh] = first_slot.try_emplace(key, slot);
    if (!fresh) {
      twins[slot] = slot - it->second;
      ++slot;
      return;
    }
    for (int d = 0; d < 3; ++d) residuals.push_back(zigzag16(qi[3 * x + size_t(d)] - pred[d]));
    residuals.push_back(0);
    ++slot;
  });
  running_byte_sums(residuals);
  w.u8(4);  // twins, then parallelogram residuals of the others in traversal order, as running byte sums
  put_stream(w, sink, twins.data(), V, 4);
  put_stream(w, sink, residuals.data(), residuals.size() / 4, 8);
  return w.bytes;
}

uint32_t zigzag32(int32_t d) { return (uint32_t(d) << 1) ^ uint32_t(d >> 31); }
int32_t unzigzag32(uint32_t z) { return int32_t((z >> 1) ^ (0u - (z & 1))); }

// An index-codec stream, possibly through one zstd frame: [u8 0 | 1][u32 n][n bytes].
void put_index_stream(Writer& w, StreamSink& sink, const std::vector<uint8_t>& codec) {
  const std::vector<uint8_t> packed = detail::zstd_pack(codec, sink.level);
  const bool zstd = !packed.empty() && packed.size() < codec.size();
  const std::vector<uint8_t>& stored = zstd ? packed : codec;
  w.u8(zstd ? 1 : 0);
  w.u32(uint32_t(stored.size()));
  w.raw(stored.data(), stored.size());
  sink.without_stage += 5 + codec.size();
}

// For each vertex s of the renumbered triangles (numbers in order of first appearance), its
// neighbours with smaller numbers (those a decoder knows when it reaches s), largest first,
// without repeats: neighbours[offsets[s] + k] for k < counts[s]. Every (tris) index must be < V.
void earlier_neighbours(std::span<const uint32_t> tris, size_t V, std::vector<uint32_t>& offsets, std::vector<uint32_t>& counts,
                        std::vector<uint32_t>& neighbours) {
  offsets.assign(V + 1, 0);
  const uint32_t* const t = tris.data();
  const size_t n = tris.size() - tris.size() % 3;
  for (size_t i = 0; i < n; i += 3) {
    ++offsets[std::max(t[i], t[i + 1]) + 1];
    ++offsets[std::max(t[i + 1], t[i + 2]) + 1];
    ++offsets[std::max(t[i + 2], t[i]) + 1];
  }
  for (size_t v = 0; v < V; ++v) offsets[v + 1] += offsets[v];
  neighbours.resize(offsets[V]);
  counts.assign(V, 0);
  uint32_t* const list = neighbours.data();
  auto add = [&](uint32_t a, uint32_t b) {
    const uint32_t hi = std::max(a, b), lo = std::min(a, b);
    uint32_t* l = list + offsets[hi];
    uint32_t c = counts[hi], k = 0;
    while (k < c && l[k] > lo) ++k;  // lists are short: a vertex's earlier neighbours
    if (k < c && l[k] == lo) return;
    for (uint32_t m = c; m > k; --m) l[m] = l[m - 1];
    l[k] = lo;
    counts[hi] = c + 1;
  };
  for (size_t i = 0; i < n; i += 3) {
    add(t[i], t[i + 1]);
    add(t[i + 1], t[i + 2]);
    add(t[i + 2], t[i]);
  }
}

// Version 6, mode 2. The triangles in strip order, with the vertices renumbered in order of first
// appearance (then the unused ones, in index order), through the index codec and zstd; then the
// renumbering. A vertex's input index is coded against the input index of one of its earlier
// neighbours (earlier_neighbours, at most the first 255; the previous vertex when it has none):
// a selector byte names the one nearest to it, and a zigzagged difference gives the rest. Input
// orders keep some locality, which the nearest neighbour finds (horse-gallop: 6.8 KB against 8.3
// KB for differences from the previous vertex). The loader gives back the input's numbering, so
// every per-vertex array keeps the input's order (what a game that skins its own vertex buffer
// needs); the renumbering is the price of that order, and docs/rig_file.md gives it in bytes.
constexpr uint32_t kMaxPredictors = 255;
std::vector<uint8_t> encode_triangles(const Rig& rig, const RigQuantization& q, StreamSink& sink) {
  Writer w;
  const size_t T = rig.triangle_count(), V = rig.vertex_count();
  if (q.lossless) {
    w.u8(0);  // raw, in order
    put_stream(w, sink, rig.triangles.data(), T, 12);
    return w.bytes;
  }
  std::vector<uint32_t> tris(rig.triangles.size());
  meshopt_optimizeVertexCacheStrip(tris.data(), rig.triangles.data(), tris.size(), V);
  std::vector<uint32_t> number(V, kNoVertex), order;
  order.reserve(V);
  for (uint32_t& x : tris) {
    if (number[x] == kNoVertex) number[x] = uint32_t(order.size()), order.push_back(x);
    x = number[x];
  }
  for (uint32_t x = 0; x < V; ++x)
    if (number[x] == kNoVertex) number[x] = uint32_t(order.size()), order.push_back(x);
  meshopt_encodeIndexVersion(1);
  std::vector<uint8_t> buf(meshopt_encodeIndexBufferBound(tris.size(), V));
  buf.resize(meshopt_encodeIndexBuffer(buf.data(), buf.size(), tris.data(), tris.size()));
  w.u8(2);  // renumbered, index codec, renumbering
  put_index_stream(w, sink, buf);
  std::vector<uint32_t> offsets, counts, neighbours;
  earlier_neighbours(tris, V, offsets, counts, neighbours);
  std::vector<uint8_t> selectors(V, 0);
  std::vector<uint32_t> deltas(V);
  for (size_t s = 0; s < V; ++s) {
    const uint32_t n = std::min(counts[s], kMaxPredictors);
    uint32_t pred = s ? order[s - 1] : 0u;
    if (n > 0) {
      uint32_t best = 0;
      auto distance = [&](uint32_t k) {
        const uint32_t d = order[s] - order[neighbours[offsets[s] + k]];
        return std::min(d, 0u - d);
      };
      for (uint32_t k = 1; k < n; ++k)
        if (distance(k) < distance(best)) best = k;
      selectors[s] = uint8_t(best);
      pred = order[neighbours[offsets[s] + best]];
    }
    deltas[s] = zigzag32(int32_t(order[s] - pred));
  }
  put_stream(w, sink, selectors.data(), V, 1);
  put_stream(w, sink, deltas.data(), V, 4);
  return w.bytes;
}

// Row-major rotation of a unit quaternion stored (x, y, z, w).
void quat_to_matrix(const float* q, float R[9]) {
  const float x = q[0], y = q[1], z = q[2], w = q[3];
  R[0] = 1 - 2 * (y * y + z * z), R[1] = 2 * (x * y - w * z), R[2] = 2 * (x * z + w * y);
  R[3] = 2 * (x * y + w * z), R[4] = 1 - 2 * (x * x + z * z), R[5] = 2 * (y * z - w * x);
  R[6] = 2 * (x * z - w * y), R[7] = 2 * (y * z + w * x), R[8] = 1 - 2 * (x * x + y * y);
}

// `order` lists the vertices in storage order (the positions' traversal order from version 3 on,
// which keeps mesh neighbours, and so equal bone sets, adjacent for the vertex codec).
// What the skin's weight rounding needs of each vertex that no quantization setting changes, so
// that the writer's quantization ladder computes it once: the influences, merged by bone and
// sorted by bone index (neighbours with the same bones then store the same bytes), and the Gram
// matrix G_ab = Σ_k y_ak·y_bk of their motions y_jk = R_jk v + t_jk (row-major, n x n in 4 x 4).
struct SkinBasis {
  std::vector<std::array<std::pair<uint32_t, double>, 4>> influences;  // V
  std::vector<uint8_t> counts;                                         // V
  std::vector<std::array<double, 16>> gram;                            // V
};

SkinBasis skin_basis(const Rig& rig) {
  const size_t V = rig.vertex_count(), J = rig.bone_count(), F = rig.frame_count();
  SkinBasis out;
  out.influences.resize(V);
  out.counts.resize(V);
  out.gram.assign(V, {});
  std::vector<float> motion(9 * F * J);  // row-major rotation of every (k, j)
  for (size_t e = 0; e < F * J; ++e) quat_to_matrix(&rig.rotations[4 * e], &motion[9 * e]);
  for (size_t i = 0; i < V; ++i) {
    std::array<std::pair<uint32_t, double>, 4>& inf = out.influences[i];
    int n = 0;
    for (int s = 0; s < 4; ++s) {
      const float wt = rig.skin_weights[4 * i + size_t(s)];
      if (!(wt > 0)) continue;
      const uint32_t b = rig.skin_bones[4 * i + size_t(s)];
      auto it = std::find_if(inf.begin(), inf.begin() + n, [&](auto& e) { return e.first == b; });
      if (it != inf.begin() + n)
        it->second += wt;
      else
        inf[size_t(n++)] = {b, wt};
    }
    sort_small(inf, n);
    out.counts[i] = uint8_t(n);
    if (n < 2) continue;
    double* G = out.gram[i].data();
    const float* v = &rig.rest_positions[3 * i];
    for (size_t k = 0; k < F; ++k) {
      double y[4][3];
      for (int a = 0; a < n; ++a) {
        const size_t e = k * J + inf[size_t(a)].first;
        const float* R = &motion[9 * e];
        const float* t = &rig.translations[3 * e];
        for (int c = 0; c < 3; ++c) y[a][c] = double(R[3 * c]) * v[0] + double(R[3 * c + 1]) * v[1] + double(R[3 * c + 2]) * v[2] + t[c];
      }
      for (int a = 0; a < n; ++a)
        for (int b = a; b < n; ++b) G[4 * a + b] += y[a][0] * y[b][0] + y[a][1] * y[b][1] + y[a][2] * y[b][2];
    }
    for (int a = 0; a < n; ++a)
      for (int b = 0; b < a; ++b) G[4 * a + b] = G[4 * b + a];
  }
  return out;
}

std::vector<uint8_t> encode_skin(const Rig& rig, const RigQuantization& q, std::span<const uint32_t> order,
                                 std::span<const uint32_t> from, std::span<const uint32_t> twins, const SkinBasis& basis,
                                 StreamSink& sink) {
  Writer w;
  const size_t V = rig.vertex_count(), J = rig.bone_count();
  if (q.lossless) {
    w.u8(2);
    put_stream(w, sink, rig.skin_bones.data(), V, 8);
    put_stream(w, sink, rig.skin_weights.data(), V, 16);
    return w.bytes;
  }
  const int width = J <= 255 ? 1 : 2;
  const uint32_t sentinel = width == 1 ? 0xffu : 0xffffu;
  const uint32_t max_q = (1u << q.weight_bits) - 1;
  std::vector<uint8_t> bones8(width == 1 ? 4 * V : 0, uint8_t(sentinel));
  std::vector<uint16_t> bones16(width == 2 ? 4 * V : 0, uint16_t(sentinel));
  std::vector<uint16_t> weights(4 * V, 0);
  const size_t F = rig.frame_count();
  for (size_t slot = 0; slot < V; ++slot) {
    const size_t i = order[slot];
    std::array<std::pair<uint32_t, double>, 4> inf = basis.influences[i];
    const int n = basis.counts[i];
    // Largest-remainder rounding to integers that sum to max_q; influences that round to 0 go.
    double sum = 0;
    for (int s = 0; s < n; ++s) sum += inf[size_t(s)].second;
    std::array<uint32_t, 4> qs{};
    std::array<std::pair<double, int>, 4> frac{};
    uint32_t total = 0;
    for (int s = 0; s < n; ++s) {
      const double x = inf[size_t(s)].second / sum * max_q;
      qs[size_t(s)] = uint32_t(std::floor(x));
      total += qs[size_t(s)];
      frac[size_t(s)] = {-(x - std::floor(x)), s};
    }
    sort_small(frac, n);
    for (int s = 0; total < max_q; ++s, ++total) ++qs[size_t(frac[size_t(s % n)].second)];
    if (n > 1 && F > 0) {
      // Of the roundings that take each weight down or up and keep the sum, the one whose error in
      // the vertex's motion, δᵀ G δ (SkinBasis), is least (largest-remainder rounding is one of them).
      const double* G = basis.gram[i].data();
      std::array<double, 4> x{};
      for (int s = 0; s < n; ++s) x[size_t(s)] = inf[size_t(s)].second / sum * max_q;
      double best = -1;
      std::array<uint32_t, 4> chosen = qs;
      for (uint32_t mask = 0; mask < (1u << n); ++mask) {
        std::array<uint32_t, 4> c{};
        uint32_t t = 0;
        for (int s = 0; s < n; ++s) c[size_t(s)] = uint32_t(std::floor(x[size_t(s)])) + ((mask >> s) & 1u), t += c[size_t(s)];
        if (t != max_q) continue;
        std::array<double, 4> d{};
        for (int s = 0; s < n; ++s) d[size_t(s)] = (double(c[size_t(s)]) - x[size_t(s)]) / max_q;
        double e = 0;
        for (int a = 0; a < n; ++a)
          for (int b = 0; b < n; ++b) e += d[size_t(a)] * G[4 * a + b] * d[size_t(b)];
        if (best < 0 || e < best) best = e, chosen = c;
      }
      qs = chosen;
    }
    int m = 0;
    for (int s = 0; s < n; ++s)
      if (qs[size_t(s)] > 0) inf[size_t(m)] = inf[size_t(s)], qs[size_t(m)] = qs[size_t(s)], ++m;
    for (int s = 0; s < m; ++s) {
      if (width == 1)
        bones8[4 * slot + size_t(s)] = uint8_t(inf[size_t(s)].first);
      else
        bones16[4 * slot + size_t(s)] = uint16_t(inf[size_t(s)].first);
      if (s + 1 < m) weights[4 * slot + size_t(s)] = uint16_t(qs[size_t(s)]);  // the last one is implied
    }
  }
  // Version 6: a twin (encode_positions) whose bones and weights equal its twin's is a copy; the
  // section lists, for each twin in slot order, whether it is one, and stores nothing else of it.
  std::vector<uint8_t> copies;
  std::vector<uint8_t> stored(V, 1);
  for (size_t slot = 0; slot < V; ++slot) {
    if (!twins[slot]) continue;
    const size_t t = slot - twins[slot];
    const bool same = (width == 1 ? std::equal(&bones8[4 * slot], &bones8[4 * slot + 4], &bones8[4 * t])
                                  : std::equal(&bones16[4 * slot], &bones16[4 * slot + 4], &bones16[4 * t])) &&
                      std::equal(&weights[4 * slot], &weights[4 * slot + 4], &weights[4 * t]);
    copies.push_back(same ? 1 : 0);
    stored[slot] = !same;
  }
  w.u8(uint8_t(width));
  put_stream(w, sink, copies.data(), copies.size(), 1);
  std::vector<uint8_t> kept8;
  std::vector<uint16_t> kept16;
  for (size_t slot = 0; slot < V; ++slot) {
    if (!stored[slot]) continue;
    if (width == 1)
      kept8.insert(kept8.end(), &bones8[4 * slot], &bones8[4 * slot + 4]);
    else
      kept16.insert(kept16.end(), &bones16[4 * slot], &bones16[4 * slot + 4]);
  }
  if (width == 1)
    put_stream(w, sink, kept8.data(), kept8.size() / 4, 4);
  else
    put_stream(w, sink, kept16.data(), kept16.size() / 4, 8);
  // Version 5: each weight as its residual from predict_weights, stored as running sums (as the
  // positions are) so that the codec's own difference gives the residual back. Copies take part
  // in later predictions but store no residual.
  std::vector<int32_t> residual;
  residual.reserve(3 * V);
  for (size_t slot = 0; slot < V; ++slot) {
    if (!stored[slot]) continue;
    int32_t pred[3];
    if (width == 1)
      predict_weights(slot, &from[3 * slot], bones8.data(), weights.data(), pred);
    else
      predict_weights(slot, &from[3 * slot], bones16.data(), weights.data(), pred);
    for (size_t d = 0; d < 3; ++d) residual.push_back(int32_t(weights[4 * slot + d]) - pred[d]);
  }
  const size_t n = residual.size() / 3;
  if (q.weight_bits <= 8) {
    // Version 4 on: one byte per weight when they fit. The codec still spends 2 bits per 16
    // vertices on each all-zero byte column (horse-gallop at 30 bones, 7 bits: 12,851 -> 12,323 B).
    std::vector<uint8_t> narrow(4 * n, 0);
    uint8_t sum[3] = {0, 0, 0};
    for (size_t e = 0; e < n; ++e)
      for (size_t d = 0; d < 3; ++d) narrow[4 * e + d] = sum[d] = uint8_t(sum[d] + uint8_t(residual[3 * e + d]));
    put_stream(w, sink, narrow.data(), n, 4);
  } else {
    std::vector<uint16_t> lanes(4 * n, 0);
    for (size_t e = 0; e < n; ++e)
      for (size_t d = 0; d < 3; ++d) lanes[4 * e + d] = zigzag16(residual[3 * e + d]);
    running_byte_sums(lanes);
    put_stream(w, sink, lanes.data(), n, 8);
  }
  return w.bytes;
}

// Version 6: a coding byte first, 0 for the section as version 5 stores it, 1 for one zstd frame of
// those bytes (bone names repeat prefixes).
std::vector<uint8_t> encode_skeleton(const Rig& rig, StreamSink& sink) {
  Writer w;
  w.u32(uint32_t(rig.bone_count()));
  for (int32_t p : rig.parents) w.i32(p);
  for (float v : rig.joints) w.f32(v);
  for (size_t j = 0; j < rig.bone_count(); ++j) w.str(j < rig.bone_names.size() ? rig.bone_names[j] : std::string());
  sink.without_stage += 1 + w.bytes.size();
  std::vector<uint8_t> packed = detail::zstd_pack(w.bytes, sink.level);
  Writer out;
  const bool zstd = !packed.empty() && packed.size() < w.bytes.size() && 64 * packed.size() + 65536 >= w.bytes.size();
  out.u8(zstd ? 1 : 0);
  out.raw(zstd ? packed.data() : w.bytes.data(), zstd ? packed.size() : w.bytes.size());
  return out.bytes;
}

// Quantized local tracks, with error compensation: each bone's local transform is taken relative
// to its parent's *decoded* global transform, so quantization error does not accumulate down the
// chain. Bone j's rotation has p.rotation_bits[j] bits and its translation is a multiple of
// 2^p.translation_shift[j] units of p.translation_unit (track_precision.h).
struct QuantizedTracks {
  std::vector<int16_t> rotations;     // F x J x 4, from meshopt_encodeFilterQuat
  std::vector<int32_t> translations;  // F x J x 3 (x, y, z, 0 padding is not needed: 12 bytes)
};

QuantizedTracks quantize_tracks(const Rig& rig, const TrackPrecision& p) {
  const size_t J = rig.bone_count(), F = rig.frame_count();
  const float translation_step = float(p.translation_unit);
  QuantizedTracks out{std::vector<int16_t>(4 * F * J), std::vector<int32_t>(3 * F * J)};
  std::vector<float> l_rot(4 * J), l_trans(3 * J), d_rot(4 * J), d_trans(3 * J);
  std::span<const int32_t> parents(rig.parents);
  std::span<const float> joints(rig.joints);
  for (size_t k = 0; k < F; ++k) {
    for (size_t j = 0; j < J; ++j) {
      // Original global of j; decoded global of its parent (already computed, parents[j] < j).
      std::copy_n(&rig.rotations[4 * (k * J + j)], 4, &d_rot[4 * j]);
      std::copy_n(&rig.translations[3 * (k * J + j)], 3, &d_trans[3 * j]);
      global_to_local_bone<float>(j, parents, joints, d_rot, d_trans, l_rot, l_trans);
      int16_t* qr = &out.rotations[4 * (k * J + j)];
      normalize4(&l_rot[4 * j]);
      meshopt_encodeFilterQuat(qr, 1, 8, p.rotation_bits[j], &l_rot[4 * j]);
      int16_t dec[4] = {qr[0], qr[1], qr[2], qr[3]};
      meshopt_decodeFilterQuat(dec, 1, 8);
      for (int c = 0; c < 4; ++c) l_rot[4 * j + size_t(c)] = decode_quat_component(dec[c]);
      normalize4(&l_rot[4 * j]);
      for (int c = 0; c < 3; ++c) {
        const double multiple = std::ldexp(1.0, p.translation_shift[j]);
        const double v = multiple * std::round(double(l_trans[3 * j + size_t(c)]) / translation_step / multiple);
        const int32_t qi = int32_t(std::clamp(v, -2147483647.0, 2147483647.0));
        out.translations[3 * (k * J + j) + size_t(c)] = qi;
        l_trans[3 * j + size_t(c)] = float(qi) * translation_step;
      }
      local_to_global_bone<float>(j, parents, joints, l_rot, l_trans, d_rot, d_trans);
    }
  }
  return out;
}

template <class T>
std::vector<T> reorder(const std::vector<T>& frame_major, size_t F, size_t J, size_t width, bool to_frame_major) {
  if (to_frame_major) return frame_major;
  std::vector<T> out(frame_major.size());
  for (size_t k = 0; k < F; ++k)
    for (size_t j = 0; j < J; ++j) std::copy_n(&frame_major[width * (k * J + j)], width, &out[width * (j * F + k)]);
  return out;
}

// One clip's quantized tracks, frames [k0, k0 + n) of `t`: a layout byte (0 track-major, 1
// frame-major; the writer measures both and keeps the smaller: track-major keeps a bone's frames
// adjacent, frame-major sibling bones), then the rotations and translations (version 7).
void put_clip_tracks(Writer& w, StreamSink& sink, const QuantizedTracks& t, size_t k0, size_t n, size_t J) {
  const std::vector<int16_t> rot(t.rotations.begin() + std::ptrdiff_t(4 * k0 * J), t.rotations.begin() + std::ptrdiff_t(4 * (k0 + n) * J));
  const std::vector<int32_t> trans(t.translations.begin() + std::ptrdiff_t(3 * k0 * J),
                                   t.translations.begin() + std::ptrdiff_t(3 * (k0 + n) * J));
  size_t best = std::numeric_limits<size_t>::max();
  bool frame_major = true;
  for (bool fm : {false, true}) {
    const auto r = reorder(rot, n, J, 4, fm);
    const auto tr = reorder(trans, n, J, 3, fm);
    Writer trial;
    StreamSink trial_sink{sink.level};
    put_stream(trial, trial_sink, r.data(), n * J, 8, 2);
    put_stream(trial, trial_sink, tr.data(), n * J, 12, 4);
    if (trial.bytes.size() < best) best = trial.bytes.size(), frame_major = fm;
  }
  w.u8(frame_major ? 1 : 0);
  const auto r = reorder(rot, n, J, 4, frame_major);
  const auto tr = reorder(trans, n, J, 3, frame_major);
  put_stream(w, sink, r.data(), n * J, 8, 2);
  put_stream(w, sink, tr.data(), n * J, 12, 4);
}

// Version 7: the clips' tracks one after another, each on its own (put_clip_tracks; lossless: the
// layout byte 1, then the global tracks as float32), so that a clip added later leaves the bytes
// of the others as they are.
std::vector<uint8_t> encode_tracks(const Rig& rig, const RigQuantization& q, const TrackPrecision& p, StreamSink& sink) {
  const size_t J = rig.bone_count();
  Writer w;
  const std::vector<Clip> clips = rig.clip_list();
  if (q.lossless) {
    for (const Clip& c : clips) {
      w.u8(1);
      put_stream(w, sink, &rig.rotations[4 * c.first_frame * J], c.frame_count * J, 16);
      put_stream(w, sink, &rig.translations[3 * c.first_frame * J], c.frame_count * J, 12);
    }
    return w.bytes;
  }
  const QuantizedTracks t = quantize_tracks(rig, p);
  for (const Clip& c : clips) put_clip_tracks(w, sink, t, c.first_frame, c.frame_count, J);
  return w.bytes;
}

// Version 8's SRCE: [u8 linked]; when 1: [str path][u64 bytes][u32 crc][u32 parts][parts × (u32
// node, mesh, primitive, vertex count)][u8 map: 0 identity, 1 a stream of S u32 rig vertices].
std::vector<uint8_t> encode_source(const SourceLink& link, StreamSink& sink) {
  Writer w;
  w.u8(link.empty() ? 0 : 1);
  if (link.empty()) return std::move(w.bytes);
  w.str(link.path);
  w.u64(link.file_bytes);
  w.u32(link.file_crc32);
  w.u32(uint32_t(link.parts.size()));
  for (const SourcePart& p : link.parts) w.u32(p.node), w.u32(p.mesh), w.u32(p.primitive), w.u32(p.vertex_count);
  w.u8(link.vertices.empty() ? 0 : 1);
  if (!link.vertices.empty()) {
    w.u32(uint32_t(link.vertices.size()));
    put_stream(w, sink, link.vertices.data(), link.vertices.size(), 4, 4);
  }
  return std::move(w.bytes);
}

// ---- section decoders ----

// Quantized streams decode into these before dequantization. One set per thread, reused across
// loads, so a loader that runs repeatedly stops allocating after its first file.
struct DecodeScratch {
  std::vector<uint16_t> positions, bones16, weights, unorm16;
  std::vector<uint8_t> bones8, weights8;
  std::vector<int16_t> rotations;
  std::vector<int32_t> translations;
  std::vector<float> l_rot, l_trans;
  std::vector<int32_t> quantized;
  std::vector<uint8_t> seen;
  std::vector<uint32_t> order;  // the positions' traversal order, for the skin (version 3)
  std::vector<uint32_t> from;   // and where each prediction came from, for the weights (version 5)
  std::vector<uint32_t> slot_of;
  std::vector<uint32_t> renumbering, offsets, counts, neighbours;  // TRIS mode 2 (version 6)
  std::vector<uint32_t> twins;  // VPOS mode 4 (version 6), per storage slot; all 0 before
  std::vector<uint8_t> copies, copy_flags;  // SKIN (version 6)
  std::vector<uint8_t> selectors;
};
DecodeScratch& scratch() {
  thread_local DecodeScratch s;
  return s;
}

Status decode_positions(std::span<const uint8_t> bytes, const Meta& m, Rig& rig) {
  Reader r(bytes, "VPOS", m.version >= 6);
  // Version 1 has no mode byte: float32 when lossless, else quantized in index order.
  const uint8_t mode = m.version >= 2 ? r.u8("mode") : ((m.flags & kFlagLossless) ? 0 : 2);
  if (r.failed()) return Error{r.error()};
  if ((mode == 0) != bool(m.flags & kFlagLossless)) return Error{"section VPOS: mode " + std::to_string(mode) + " contradicts META"};
  if (mode == 0) {
    if (!get_vertex_stream(r, rig.rest_positions, m.V, 12, "rest positions")) return Error{r.error()};
  } else if (mode == 1 || mode == 2 || (mode == 3 && m.version >= 4) || (mode == 4 && m.version >= 6)) {
    // Mode 4: the twins (encode_positions) first; a twin stores no residual.
    std::vector<uint32_t>& twins = scratch().twins;
    size_t stored = m.V;
    if (mode == 4) {
      if (!get_vertex_stream(r, twins, m.V, 4, "twins")) return Error{r.error()};
      uint32_t bad = 0;
      for (size_t slot = 0; slot < twins.size(); ++slot) {
        bad |= uint32_t(twins[slot] > slot);
        stored -= twins[slot] != 0;
      }
      if (bad) return Error{"section VPOS: a twin points before the first vertex"};
    }
    std::vector<uint16_t>& qp = scratch().positions;
    if (!get_vertex_stream(r, qp, stored, 8, "rest positions")) return Error{r.error()};
    if (mode != 4) twins.assign(m.V, 0);  // only now: the stream has shown that V is plausible
    rig.rest_positions.resize(3 * size_t(m.V));
    const int32_t maxq = int32_t((1u << m.grid.bits) - 1);
    if (mode == 2) {
      for (size_t n = 0; n < 3 * size_t(m.V); ++n) {
        const uint16_t v = qp[4 * (n / 3) + n % 3];
        if (v > maxq) return Error{"section VPOS: a coordinate exceeds the stated " + std::to_string(m.grid.bits) + " bits"};
        rig.rest_positions[n] = dequantize_position(m.grid, int(n % 3), v);
      }
    } else {
      std::vector<int32_t>& qi = scratch().quantized;
      qi.resize(3 * size_t(m.V));
      int32_t* const out = qi.data();
      const uint16_t* residual = qp.data();
      const bool sums = mode >= 3;
      uint8_t low[3] = {0, 0, 0}, high[3] = {0, 0, 0};
      bool bad = false;
      std::vector<uint32_t>& order = scratch().order;
      order.resize(m.V);
      scratch().from.resize(3 * size_t(m.V));
      scratch().slot_of.resize(m.V);
      TraversalRecorder record{order.data(), scratch().from.data(), scratch().slot_of.data()};
      const uint32_t* const twin = twins.data();
      traverse_predict(rig.triangles, m.V, qi, scratch().seen, [&](uint32_t x, const int32_t pred[3], const uint32_t f[3]) {
        const uint32_t slot = record.next;
        record(x, f);
        if (twin[slot]) {  // an earlier slot, so already decoded
          const uint32_t y = order[slot - twin[slot]];
          for (int d = 0; d < 3; ++d) out[3 * x + size_t(d)] = out[3 * y + size_t(d)];
          return;
        }
        for (int d = 0; d < 3; ++d) {
          const int32_t rd = sums ? residual_from_sums(reinterpret_cast<const uint8_t*>(residual + d), low[d], high[d])
                                  : unzigzag16(residual[d]);
          const int32_t v = int32_t(uint16_t(uint32_t(pred[d] + rd)));
          bad |= v > maxq;
          out[3 * x + size_t(d)] = v;
        }
        residual += 4;
      });
      if (bad) return Error{"section VPOS: a coordinate exceeds the stated " + std::to_string(m.grid.bits) + " bits"};
      float* const rest = rig.rest_positions.data();
      for (size_t i = 0; i < size_t(m.V); ++i)
        for (int c = 0; c < 3; ++c) rest[3 * i + size_t(c)] = dequantize_position(m.grid, c, uint16_t(out[3 * i + size_t(c)]));
    }
  } else {
    return Error{"section VPOS: unknown mode " + std::to_string(mode)};
  }
  if (!r.at_end()) return Error{"section VPOS: unexpected bytes after the positions"};
  if (!finite_all(rig.rest_positions)) return Error{"section VPOS: a position is not finite"};
  return {};
}

// TRIS mode 2 (encode_triangles): the renumbered triangles, then the renumbering, which must name
// every vertex exactly once.
Status decode_renumbered_triangles(Reader& r, const Meta& m, Rig& rig) {
  const uint8_t coding = r.u8("index coding");
  const uint32_t stored_size = r.u32("index stream size");
  auto stored = r.take(stored_size, "index stream");
  if (r.failed()) return Error{r.error()};
  if (coding > 1) return Error{"section TRIS: unknown index coding " + std::to_string(coding)};
  std::span<const uint8_t> codec = stored;
  if (coding == 1) {
    const unsigned long long size = ZSTD_getFrameContentSize(stored.data(), stored.size());
    if (size == ZSTD_CONTENTSIZE_ERROR || size == ZSTD_CONTENTSIZE_UNKNOWN || size > 64 * uint64_t(stored_size) + 65536)
      return Error{"section TRIS: the index stream is not a zstd frame of a plausible size"};
    std::vector<uint8_t>& unpacked = stage_scratch();
    unpacked.resize(size_t(size));
    std::string why;
    if (!detail::zstd_unpack(stored, unpacked, why)) return Error{"section TRIS: index stream: " + why};
    codec = unpacked;
  }
  if (m.T > codec.size())  // the index codec spends at least one byte per triangle
    return Error{"section TRIS: " + std::to_string(codec.size()) + " bytes cannot hold " + std::to_string(m.T) + " triangles"};
  rig.triangles.resize(3 * size_t(m.T));
  if (meshopt_decodeIndexBuffer(rig.triangles.data(), rig.triangles.size(), 4, codec.data(), codec.size()) != 0)
    return Error{"section TRIS: the index codec rejected the data"};
  const size_t V = m.V;
  uint32_t out_of_range = 0;
  for (uint32_t v : rig.triangles) out_of_range |= uint32_t(v >= V);
  if (out_of_range) return Error{"section TRIS: a renumbered vertex index is out of range"};
  std::vector<uint8_t>& selectors = scratch().selectors;
  std::vector<uint32_t>& original = scratch().renumbering;
  if (!get_vertex_stream(r, selectors, V, 1, "renumbering selectors") || !get_vertex_stream(r, original, V, 4, "renumbering"))
    return Error{r.error()};
  std::vector<uint32_t>& offsets = scratch().offsets;
  std::vector<uint32_t>& counts = scratch().counts;
  std::vector<uint32_t>& neighbours = scratch().neighbours;
  earlier_neighbours(rig.triangles, V, offsets, counts, neighbours);
  std::vector<uint8_t>& named = scratch().seen;
  named.assign(V, 0);
  for (size_t s = 0; s < V; ++s) {
    const uint32_t n = std::min(counts[s], kMaxPredictors), k = selectors[s];
    if (k >= std::max(n, 1u)) return Error{"section TRIS: renumbering selector " + std::to_string(k) + " names no neighbour"};
    const uint32_t pred = n > 0 ? original[neighbours[offsets[s] + k]] : s ? original[s - 1] : 0u;
    const uint32_t x = pred + uint32_t(unzigzag32(original[s]));
    if (x >= V || named[x]) return Error{"section TRIS: the renumbering does not name every vertex exactly once"};
    named[x] = 1;
    original[s] = x;
  }
  for (uint32_t& v : rig.triangles) v = original[v];
  return {};
}

Status decode_triangles(std::span<const uint8_t> bytes, const Meta& m, Rig& rig) {
  Reader r(bytes, "TRIS", m.version >= 6);
  const uint8_t mode = r.u8("mode");
  if (r.failed()) return Error{r.error()};
  if (mode == 0) {
    if (!get_vertex_stream(r, rig.triangles, m.T, 12, "triangles")) return Error{r.error()};
  } else if (mode == 2 && m.version >= 6) {
    if (Status st = decode_renumbered_triangles(r, m, rig); !st) return st;
  } else if (mode == 1) {
    const uint32_t n = r.u32("index stream size");
    auto s = r.take(n, "index stream");
    if (r.failed()) return Error{r.error()};
    if (m.T > s.size())  // the index codec spends at least one byte per triangle
      return Error{"section TRIS: " + std::to_string(n) + " bytes cannot hold " + std::to_string(m.T) + " triangles"};
    rig.triangles.resize(3 * size_t(m.T));
    if (meshopt_decodeIndexBuffer(rig.triangles.data(), rig.triangles.size(), 4, s.data(), s.size()) != 0)
      return Error{"section TRIS: the index codec rejected the data"};
  } else {
    return Error{"section TRIS: unknown mode " + std::to_string(mode)};
  }
  if (!r.at_end()) return Error{"section TRIS: unexpected bytes after the triangles"};
  // An OR of comparisons, then the message: the common case is one vectorised pass without a
  // loop-carried max (which x86-64's baseline SSE2 has no unsigned instruction for).
  const uint32_t V = m.V;
  uint32_t out_of_range = 0;
  for (uint32_t v : rig.triangles) out_of_range |= uint32_t(v >= V);
  if (out_of_range) {
    const uint32_t max_index = *std::max_element(rig.triangles.begin(), rig.triangles.end());
    return Error{"section TRIS: vertex index " + std::to_string(max_index) + " is out of range"};
  }
  return {};
}

Status decode_skin(std::span<const uint8_t> bytes, const Meta& m, Rig& rig) {
  Reader r(bytes, "SKIN", m.version >= 6);
  const uint8_t width = r.u8("index width");
  if (r.failed()) return Error{r.error()};
  const size_t V = m.V;
  if (m.flags & kFlagLossless) {
    if (width != 2) return Error{"section SKIN: a lossless file stores 16-bit bone indices"};
    if (!get_vertex_stream(r, rig.skin_bones, V, 8, "bone indices") ||
        !get_vertex_stream(r, rig.skin_weights, V, 16, "weights"))
      return Error{r.error()};
    if (!r.at_end()) return Error{"section SKIN: unexpected bytes after the weights"};
    return {};
  }
  if (width != 1 && width != 2) return Error{"section SKIN: index width " + std::to_string(width) + " is neither 1 nor 2"};
  if (width == 1 && m.J > 255) return Error{"section SKIN: 8-bit indices cannot name " + std::to_string(m.J) + " bones"};
  std::vector<uint8_t>& b8 = scratch().bones8;
  std::vector<uint16_t>& b16 = scratch().bones16;
  std::vector<uint16_t>& q = scratch().weights;
  // Version 6: which twins (VPOS) are copies of their twin's skin; the streams skip them.
  std::vector<uint8_t>& copy = scratch().copies;
  const std::vector<uint32_t>& twins = scratch().twins;
  size_t kept = V;
  if (m.version >= 6) {
    if (twins.size() != V) return Error{"section SKIN: the positions named no twins"};
    size_t D = 0;
    for (uint32_t t : twins) D += t != 0;
    std::vector<uint8_t>& flags = scratch().copy_flags;
    if (!get_vertex_stream(r, flags, D, 1, "copies")) return Error{r.error()};
    copy.assign(V, 0);
    for (size_t slot = 0, k = 0; slot < V; ++slot) {
      if (!twins[slot]) continue;
      const uint8_t f = flags[k++];
      if (f > 1) return Error{"section SKIN: a copy flag is neither 0 nor 1"};
      copy[slot] = f;
      kept -= f;
    }
  } else {
    copy.assign(V, 0);
  }
  // Streams of `kept` elements, spread to their slots from the back (a slot is never before its
  // element); the copies are filled in below.
  auto spread = [&](auto& buf, size_t per) {
    buf.resize(per * V);
    for (size_t slot = V, e = kept; e > 0 && slot-- > 0;)
      if (!copy[slot]) {
        --e;
        for (size_t c = per; c-- > 0;) buf[per * slot + c] = buf[per * e + c];
      }
  };
  const bool ok = width == 1 ? get_vertex_stream(r, b8, kept, 4, "bone indices") : get_vertex_stream(r, b16, kept, 8, "bone indices");
  if (!ok) return Error{r.error()};
  const bool narrow_weights = m.version >= 4 && m.weight_bits <= 8;
  std::vector<uint8_t>& narrow = scratch().weights8;
  if (narrow_weights) {
    if (!get_vertex_stream(r, narrow, kept, 4, "weights")) return Error{r.error()};
  } else if (!get_vertex_stream(r, q, kept, 8, "weights")) {
    return Error{r.error()};
  }
  if (!r.at_end()) return Error{"section SKIN: unexpected bytes after the weights"};
  if (kept != V) {
    width == 1 ? spread(b8, 4) : spread(b16, 4);
    narrow_weights ? spread(narrow, 4) : spread(q, 4);
    for (size_t slot = 0; slot < V; ++slot) {
      if (!copy[slot]) continue;
      const size_t t = slot - twins[slot];
      for (size_t c = 0; c < 4; ++c) {
        if (width == 1)
          b8[4 * slot + c] = b8[4 * t + c];
        else
          b16[4 * slot + c] = b16[4 * t + c];
      }
    }
  }
  if (narrow_weights) {
    q.resize(4 * V);
    for (size_t n = 0; n < 4 * V; ++n) q[n] = narrow[n];
  }
  const uint32_t sentinel = width == 1 ? 0xffu : 0xffffu, max_q = (1u << m.weight_bits) - 1;
  // unorm16 of every stored level, once per load rather than a 64-bit division per weight.
  std::vector<uint16_t>& lut = scratch().unorm16;
  lut.resize(size_t(max_q) + 1);
  for (uint32_t v = 0; v <= max_q; ++v) lut[v] = uint16_t(weight_unorm16(v, max_q));
  rig.skin_bones.resize(4 * V);
  rig.skin_weights.resize(4 * V);
  // Version 3 stores the skin in the positions' traversal order; earlier versions in index order.
  const uint32_t* order = nullptr;
  const bool predicted = m.version >= 5;
  if (m.version >= 3) {
    std::vector<uint32_t>& o = scratch().order;
    std::vector<uint32_t>& from = scratch().from;
    if (o.size() != V || from.size() != 3 * V)
      traversal_order(rig.triangles, V, o, from, scratch().slot_of, scratch().quantized, scratch().seen);
    order = o.data();
  }
  if (predicted) {
    // Undo predict_weights slot by slot: every prediction reads earlier slots, already undone.
    const uint32_t* from = scratch().from.data();
    uint8_t low[3] = {0, 0, 0}, high[3] = {0, 0, 0};
    for (size_t i = 0; i < V; ++i) {
      if (copy[i]) {  // its twin is earlier, so already undone
        std::copy_n(&q[4 * (i - twins[i])], 4, &q[4 * i]);
        continue;
      }
      int32_t pred[3];
      if (width == 1)
        predict_weights(i, from + 3 * i, b8.data(), q.data(), pred);
      else
        predict_weights(i, from + 3 * i, b16.data(), q.data(), pred);
      for (size_t d = 0; d < 3; ++d) {
        if (narrow_weights) {
          const uint8_t stored = narrow[4 * i + d];
          const int8_t residual = int8_t(uint8_t(stored - low[d]));
          low[d] = stored;
          q[4 * i + d] = uint8_t(pred[d] + residual);
        } else {
          const int32_t residual = residual_from_sums(reinterpret_cast<const uint8_t*>(&q[4 * i + d]), low[d], high[d]);
          q[4 * i + d] = uint16_t(pred[d] + residual);
        }
      }
    }
  }
  for (size_t i = 0; i < V; ++i) {
    const size_t v = order ? order[i] : i;
    uint16_t* out_b = rig.skin_bones.data() + 4 * v;
    float* out_w = rig.skin_weights.data() + 4 * v;
    uint32_t b[4];
    for (int s = 0; s < 4; ++s) b[s] = width == 1 ? b8[4 * i + size_t(s)] : b16[4 * i + size_t(s)];
    const uint16_t* qv = &q[4 * i];
    // Influences are a prefix of the slots; the last one's weight is implied, later slots are empty.
    const int n = b[0] == sentinel ? 0 : b[1] == sentinel ? 1 : b[2] == sentinel ? 2 : b[3] == sentinel ? 3 : 4;
    bool bad = n == 0 || qv[3] != 0;
    for (int s = 0; s < 4; ++s) {
      const bool used = s < n;
      bad |= used ? b[s] >= m.J : b[s] != sentinel;
      bad |= s + 1 < n ? qv[s] > max_q : (s < 3 && qv[s] != 0);
    }
    if (bad) return Error{"section SKIN: vertex " + std::to_string(v) + " has malformed influences"};
    uint32_t sum = 0;
    for (int s = 0; s < 4; ++s) {
      const uint32_t u = s + 1 < n ? lut[qv[s]] : 0;
      sum += u;
      out_b[s] = s < n ? uint16_t(b[s]) : 0;
      out_w[s] = float(u) * (1.0f / 65535.0f);
    }
    if (sum > 65535) return Error{"section SKIN: vertex " + std::to_string(v) + " has weights summing above 1"};
    out_w[n - 1] = float(65535 - sum) * (1.0f / 65535.0f);
  }
  return {};
}

Status decode_skeleton(std::span<const uint8_t> section, const Meta& m, Rig& rig) {
  std::span<const uint8_t> bytes = section;
  if (m.version >= 6) {  // a coding byte: 0 plain, 1 one zstd frame of the plain bytes
    if (section.empty()) return Error{"section SKEL: truncated coding byte"};
    const uint8_t coding = section[0];
    bytes = section.subspan(1);
    if (coding == 1) {
      const unsigned long long size = ZSTD_getFrameContentSize(bytes.data(), bytes.size());
      if (size == ZSTD_CONTENTSIZE_ERROR || size == ZSTD_CONTENTSIZE_UNKNOWN || size > 64 * uint64_t(bytes.size()) + 65536)
        return Error{"section SKEL: not a zstd frame of a plausible size"};
      std::vector<uint8_t>& unpacked = stage_scratch();
      unpacked.resize(size_t(size));
      std::string why;
      if (!detail::zstd_unpack(bytes, unpacked, why)) return Error{"section SKEL: " + why};
      bytes = unpacked;
    } else if (coding != 0) {
      return Error{"section SKEL: unknown coding " + std::to_string(coding)};
    }
  }
  Reader r(bytes, "SKEL");
  const uint32_t J = r.u32("bone count");
  if (r.failed()) return Error{r.error()};
  if (J != m.J) return Error{"section SKEL: " + std::to_string(J) + " bones, META says " + std::to_string(m.J)};
  if (bytes.size() < 4 + size_t(J) * 20) return Error{"section SKEL: truncated"};
  rig.parents.resize(J);
  rig.joints.resize(3 * size_t(J));
  rig.bone_names.resize(J);
  for (uint32_t j = 0; j < J; ++j) {
    rig.parents[j] = r.i32("parents");
    if (rig.parents[j] < -1 || rig.parents[j] >= int32_t(j))
      return Error{"section SKEL: bone " + std::to_string(j) + " has parent " + std::to_string(rig.parents[j]) +
                   " (parents must come first)"};
  }
  for (float& v : rig.joints) v = r.f32("joints");
  for (auto& name : rig.bone_names) name = r.str("bone names");
  if (r.failed()) return Error{r.error()};
  if (!r.at_end()) return Error{"section SKEL: unexpected bytes after the names"};
  if (!finite_all(rig.joints)) return Error{"section SKEL: a joint position is not finite"};
  return {};
}

// Version 7's per-clip tracks (encode_tracks) into frame-major `qr` (F·J × 4) and `qt` (× 3), or,
// lossless, into the rig's global tracks.
Status decode_clip_tracks(Reader& r, const Meta& m, Rig& rig, std::vector<int16_t>& qr, std::vector<int32_t>& qt) {
  const size_t J = m.J;
  const bool lossless = m.flags & kFlagLossless;
  std::vector<int16_t> clip_r;
  std::vector<int32_t> clip_t;
  std::vector<float> clip_fr, clip_ft;
  for (size_t c = 0; c < m.clips.size(); ++c) {
    const Clip& clip = m.clips[c];
    const size_t n = clip.frame_count, k0 = clip.first_frame;
    const uint8_t layout = r.u8("clip track layout");
    if (r.failed()) return Error{r.error()};
    if (layout > 1 || (lossless && layout != 1))
      return Error{"section TRAK: clip " + std::to_string(c) + " has track layout " + std::to_string(layout)};
    if (lossless) {
      if (!get_vertex_stream(r, clip_fr, n * J, 16, "rotations") || !get_vertex_stream(r, clip_ft, n * J, 12, "translations"))
        return Error{r.error()};
      if (c == 0) rig.rotations.resize(4 * m.F * J), rig.translations.resize(3 * m.F * J);
      std::copy(clip_fr.begin(), clip_fr.end(), rig.rotations.begin() + std::ptrdiff_t(4 * k0 * J));
      std::copy(clip_ft.begin(), clip_ft.end(), rig.translations.begin() + std::ptrdiff_t(3 * k0 * J));
      continue;
    }
    if (!get_vertex_stream(r, clip_r, n * J, 8, "rotations", 2) || !get_vertex_stream(r, clip_t, n * J, 12, "translations", 4))
      return Error{r.error()};
    if (c == 0) qr.resize(4 * m.F * J), qt.resize(3 * m.F * J);
    for (size_t k = 0; k < n; ++k)
      for (size_t j = 0; j < J; ++j) {
        const size_t e = layout ? k * J + j : j * n + k, out = (k0 + k) * J + j;
        std::copy_n(&clip_r[4 * e], 4, &qr[4 * out]);
        std::copy_n(&clip_t[3 * e], 3, &qt[3 * out]);
      }
  }
  return {};
}

Status decode_tracks(std::span<const uint8_t> bytes, const Meta& m, Rig& rig) {
  Reader r(bytes, "TRAK", m.version >= 6);
  const size_t J = m.J, F = m.F;
  if (F > std::numeric_limits<size_t>::max() / 64 / std::max<size_t>(J, 1)) return Error{"section TRAK: too many frames"};
  const size_t N = F * J;
  std::vector<int16_t>& qr = scratch().rotations;
  std::vector<int32_t>& qt = scratch().translations;
  if (m.version >= 7) {
    if (Status st = decode_clip_tracks(r, m, rig, qr, qt); !st) return st;
    if (!r.at_end()) return Error{"section TRAK: unexpected bytes after the last clip"};
  }
  if (m.flags & kFlagLossless) {
    if (m.version < 7) {
      if (!get_vertex_stream(r, rig.rotations, N, 16, "rotations") || !get_vertex_stream(r, rig.translations, N, 12, "translations"))
        return Error{r.error()};
      if (!r.at_end()) return Error{"section TRAK: unexpected bytes after the translations"};
    }
  } else {
    if (m.version < 7) {
      if (!get_vertex_stream(r, qr, N, 8, "rotations") || !get_vertex_stream(r, qt, N, 12, "translations"))
        return Error{r.error()};
      if (!r.at_end()) return Error{"section TRAK: unexpected bytes after the translations"};
    }
    meshopt_decodeFilterQuat(qr.data(), N, 8);
    const bool fm = m.version >= 7 || (m.flags & kFlagFrameMajor);
    rig.rotations.resize(4 * N);
    rig.translations.resize(3 * N);
    std::vector<float>& l_rot = scratch().l_rot;
    std::vector<float>& l_trans = scratch().l_trans;
    l_rot.resize(4 * J);
    l_trans.resize(3 * J);
    std::span<const int32_t> parents(rig.parents);
    std::span<const float> joints(rig.joints);
    for (size_t k = 0; k < F; ++k) {
      std::span<float> g_rot(&rig.rotations[4 * k * J], 4 * J), g_trans(&rig.translations[3 * k * J], 3 * J);
      for (size_t j = 0; j < J; ++j) {
        const size_t e = fm ? k * J + j : j * F + k;
        for (int c = 0; c < 4; ++c) l_rot[4 * j + size_t(c)] = decode_quat_component(qr[4 * e + size_t(c)]);
        normalize4(&l_rot[4 * j]);
        for (int c = 0; c < 3; ++c) l_trans[3 * j + size_t(c)] = float(qt[3 * e + size_t(c)]) * m.translation_step;
        local_to_global_bone<float>(j, parents, joints, l_rot, l_trans, g_rot, g_trans);
      }
    }
  }
  if (!finite_all(rig.rotations) || !finite_all(rig.translations)) return Error{"section TRAK: a transform is not finite"};
  for (size_t n = 0; n < N; ++n) {
    const float* q = &rig.rotations[4 * n];
    const float len2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    if (std::fabs(len2 - 1.0f) > 2e-3f) return Error{"section TRAK: a rotation is not a unit quaternion"};
  }
  return {};
}

Status decode_source(std::span<const uint8_t> bytes, const Meta& m, Rig& rig) {
  rig.source = {};
  if (m.version < 8) return {};
  Reader r(bytes, "SRCE", true);
  const uint8_t linked = r.u8("link flag");
  if (r.failed()) return Error{r.error()};
  if (linked > 1) return Error{"section SRCE: link flag " + std::to_string(linked) + " is neither 0 nor 1"};
  if (linked) {
    SourceLink& link = rig.source;
    link.path = r.str("source path");
    link.file_bytes = r.u64("source size");
    link.file_crc32 = r.u32("source checksum");
    const uint32_t parts = r.u32("part count");
    if (r.failed()) return Error{r.error()};
    if (link.path.empty()) return Error{"section SRCE: a link without a path"};
    if (parts == 0 || parts > bytes.size() / 16) return Error{"section SRCE: " + std::to_string(parts) + " parts cannot fit"};
    link.parts.resize(parts);
    for (SourcePart& p : link.parts)
      p.node = r.u32("part node"), p.mesh = r.u32("part mesh"), p.primitive = r.u32("part primitive"),
      p.vertex_count = r.u32("part vertex count");
    const uint8_t map = r.u8("map coding");
    if (r.failed()) return Error{r.error()};
    if (map > 1) return Error{"section SRCE: unknown map coding " + std::to_string(map)};
    if (map == 1) {
      const uint32_t S = r.u32("source vertex count");
      if (r.failed()) return Error{r.error()};
      if (S == 0) return Error{"section SRCE: an empty vertex map"};
      if (!get_vertex_stream(r, link.vertices, S, 4, "vertex map", 4)) return Error{r.error()};
    }
    if (Status st = check_source_link(link, m.V); !st) return Error{"section SRCE: " + st.message()};
  }
  if (!r.at_end()) return Error{"section SRCE: unexpected bytes after the link"};
  return {};
}

}  // namespace

Status validate_rig(const Rig& rig) {
  const size_t V = rig.vertex_count(), T = rig.triangle_count(), J = rig.bone_count();
  if (rig.rest_positions.size() != 3 * V) return Error{"the rest positions are not whole xyz triples"};
  if (rig.triangles.size() != 3 * T) return Error{"the triangle list is not a whole number of triangles"};
  if (V == 0) return Error{"the rig has no vertices"};
  if (T == 0) return Error{"the rig has no triangles"};
  if (J == 0) return Error{"the rig has no bones"};
  if (J > 65535) return Error{"the rig has more than 65535 bones"};
  if (V > 0xffffffffu || T > 0xffffffffu) return Error{"the rig is too large for the file format"};
  if (rig.skin_bones.size() != 4 * V || rig.skin_weights.size() != 4 * V) return Error{"the skin does not have 4 slots per vertex"};
  if (rig.joints.size() != 3 * J) return Error{"the joints do not match the bone count"};
  if (!rig.bone_names.empty() && rig.bone_names.size() != J) return Error{"the bone names do not match the bone count"};
  const size_t F = rig.frame_count();
  if (F == 0 || rig.rotations.size() != 4 * F * J || rig.translations.size() != 3 * F * J)
    return Error{"the tracks do not hold whole frames of every bone"};
  if (!(std::isfinite(rig.fps) && rig.fps > 0)) return Error{"fps is not a positive number"};
  if (Status st = check_clips(rig.clips, rig.frame_count()); !st) return st;
  if (!rig.clips.empty() && rig.clips[0].fps != rig.fps) return Error{"fps is not the first clip's"};
  for (size_t j = 0; j < J; ++j)
    if (rig.parents[j] < -1 || rig.parents[j] >= int32_t(j))
      return Error{"bone " + std::to_string(j) + " has parent " + std::to_string(rig.parents[j]) + " (parents must come first)"};
  for (uint32_t v : rig.triangles)
    if (v >= V) return Error{"triangle vertex " + std::to_string(v) + " is out of range"};
  for (size_t i = 0; i < V; ++i) {
    double sum = 0;
    for (int s = 0; s < 4; ++s) {
      const float w = rig.skin_weights[4 * i + size_t(s)];
      if (!(w >= 0) || !std::isfinite(w)) return Error{"vertex " + std::to_string(i) + " has a negative or non-finite weight"};
      if (w > 0 && rig.skin_bones[4 * i + size_t(s)] >= J) return Error{"vertex " + std::to_string(i) + " names a missing bone"};
      sum += w;
    }
    if (std::fabs(sum - 1.0) > 1e-3) return Error{"the weights of vertex " + std::to_string(i) + " do not sum to 1"};
  }
  if (!finite_all(rig.rest_positions) || !finite_all(rig.joints) || !finite_all(rig.rotations) || !finite_all(rig.translations))
    return Error{"the rig holds a non-finite number"};
  for (size_t n = 0; n < F * J; ++n) {
    const float* q = &rig.rotations[4 * n];
    if (std::fabs(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3] - 1.0f) > 2e-3f)
      return Error{"a track rotation is not a unit quaternion"};
  }
  if (!rig.source.empty())
    if (Status st = check_source_link(rig.source, V); !st) return Error{"the source link is unsound: " + st.message()};
  return {};
}

namespace {

// The parts of a file that no quantization setting changes (only lossless or not), so that the
// writer's quantization ladder computes them once.
struct EncodeCache {
  bool lossless = false;
  std::vector<uint8_t> triangles;            // the TRIS section
  size_t triangles_without_stage = 0;        // its size without the entropy stage
  std::vector<uint32_t> storage_order;       // the skin's vertex order
  std::vector<uint32_t> storage_from;        // TraversalRecorder's `from` slots (3 per vertex)
  std::vector<uint32_t> decoded_triangles;   // as the loader decodes them: the positions' traversal
  SkinBasis skin;                            // quantized files only
  // The sections already encoded, by the settings each depends on: the ladder's trials change one
  // quantity at a time, so most of a trial's sections are ones an earlier trial wrote.
  struct Encoded {
    std::vector<uint8_t> bytes;
    size_t without_stage = 0;
    std::vector<uint32_t> twins;  // VPOS only
  };
  mutable std::map<std::tuple<int, double>, Encoded> positions;             // level, position tolerance
  mutable std::map<std::tuple<int, double, int>, Encoded> skins;            // + weight bits
  mutable std::map<std::tuple<int, int, float, bool>, Encoded> tracks;      // level, rotation bits, translation unit, per bone
  mutable std::map<int, Encoded> skeletons;                                 // level
  mutable std::map<int, Encoded> sources;                                   // level
};

Result<EncodeCache> encode_cache(const Rig& rig, bool lossless) {
  if (Status st = validate_rig(rig); !st) return Error{st.message()};
  EncodeCache c;
  c.lossless = lossless;
  RigQuantization q;
  q.lossless = lossless;
  StreamSink sink;  // the triangles are stored once, at the final level
  c.triangles = encode_triangles(rig, q, sink);
  c.triangles_without_stage = sink.without_stage;
  // The positions are predicted along the triangles exactly as the loader will decode them.
  Meta m;
  m.version = kRigFileVersion;
  m.V = uint32_t(rig.vertex_count()), m.T = uint32_t(rig.triangle_count());
  Rig decoded;
  if (Status st = decode_triangles(c.triangles, m, decoded); !st) return Error{"internal: " + st.message()};
  c.decoded_triangles = std::move(decoded.triangles);
  if (lossless) {
    c.storage_order.resize(rig.vertex_count());
    std::iota(c.storage_order.begin(), c.storage_order.end(), 0u);
  } else {
    std::vector<int32_t> scratch_q;
    std::vector<uint8_t> seen;
    std::vector<uint32_t> slot_of;
    traversal_order(c.decoded_triangles, rig.vertex_count(), c.storage_order, c.storage_from, slot_of, scratch_q, seen);
    c.skin = skin_basis(rig);
  }
  return c;
}

// `level`: the entropy stage's zstd level. `without_stage`, when given, receives each section's
// size without the stage (file order).
Result<std::vector<uint8_t>> encode_with_cache(const Rig& rig, const RigQuantization& q, const EncodeCache& cache,
                                               int level = detail::kFinalZstdLevel,
                                               std::array<size_t, kSectionCount>* without_stage = nullptr) {
  if (q.lossless != cache.lossless) return Error{"internal: the encode cache is for the other mode"};
  if (!q.lossless) {
    if (!(q.position_tolerance > 0) || !(q.translation_tolerance > 0)) return Error{"quantization tolerances must be positive"};
    if (q.rotation_bits < 4 || q.rotation_bits > 16) return Error{"rotation bits must be in 4..16"};
    if (q.weight_bits < 1 || q.weight_bits > 16) return Error{"weight bits must be in 1..16"};
  }
  const double diag = bounding_box_diagonal(rig.rest_positions);
  const PositionGrid grid = q.lossless ? PositionGrid{} : position_grid(rig.rest_positions, q.position_tolerance);
  float translation_step = 0;
  TrackPrecision precision;
  if (!q.lossless) {
    double step = 2 * q.translation_tolerance * diag;
    double max_abs = 0;
    std::vector<float> l_rot(4 * rig.bone_count()), l_trans(3 * rig.bone_count());
    for (size_t k = 0; k < rig.frame_count(); ++k) {
      const size_t J = rig.bone_count();
      global_to_local<float>(rig.parents, rig.joints, std::span(&rig.rotations[4 * k * J], 4 * J),
                             std::span(&rig.translations[3 * k * J], 3 * J), l_rot, l_trans);
      for (float v : l_trans) max_abs = std::max(max_abs, double(std::fabs(v)));
    }
    // Leave headroom for the compensation, which shifts local translations slightly.
    const double min_unit = 2 * max_abs / 2147483647.0;
    if (!(std::max(step, min_unit) > 0)) step = 1.0;
    precision = track_precision(rig, q.rotation_bits, step, min_unit, q.per_bone_tracks);
    translation_step = float(precision.translation_unit);
    precision.translation_unit = translation_step;  // as the file states it
  }
  std::array<std::vector<uint8_t>, kSectionCount> sections;
  std::array<StreamSink, kSectionCount> sinks;
  for (auto& sink : sinks) sink.level = level;
  sections[kTris] = cache.triangles;
  sinks[kTris].without_stage = cache.triangles_without_stage;
  // Each section from the cache's memo when an earlier call with the same settings wrote it.
  auto memo = [&](auto& table, const auto& key, SectionIndex s, auto&& encode) -> const EncodeCache::Encoded& {
    auto it = table.find(key);
    if (it == table.end()) {
      EncodeCache::Encoded e;
      e.bytes = encode(e);
      e.without_stage = sinks[s].without_stage;
      it = table.emplace(key, std::move(e)).first;
    }
    sections[s] = it->second.bytes;
    sinks[s].without_stage = it->second.without_stage;
    return it->second;
  };
  const double pos_key = q.lossless ? 0.0 : q.position_tolerance;
  const auto& vpos = memo(cache.positions, std::tuple{level, pos_key}, kVpos, [&](EncodeCache::Encoded& e) {
    return encode_positions(rig, q, grid, cache.decoded_triangles, sinks[kVpos], e.twins);
  });
  memo(cache.skins, std::tuple{level, pos_key, q.lossless ? 0 : q.weight_bits}, kSkin, [&](EncodeCache::Encoded&) {
    return encode_skin(rig, q, cache.storage_order, cache.storage_from, vpos.twins, cache.skin, sinks[kSkin]);
  });
  memo(cache.skeletons, level, kSkel, [&](EncodeCache::Encoded&) { return encode_skeleton(rig, sinks[kSkel]); });
  memo(cache.tracks, std::tuple{level, q.lossless ? 0 : q.rotation_bits, translation_step, q.per_bone_tracks}, kTrak,
       [&](EncodeCache::Encoded&) { return encode_tracks(rig, q, precision, sinks[kTrak]); });
  memo(cache.sources, level, kSrce, [&](EncodeCache::Encoded&) { return encode_source(rig.source, sinks[kSrce]); });
  Meta m;
  m.flags = q.lossless ? kFlagLossless : 0;  // version 7: each clip states its own track layout
  m.V = uint32_t(rig.vertex_count()), m.T = uint32_t(rig.triangle_count());
  m.J = uint32_t(rig.bone_count()), m.F = uint32_t(rig.frame_count());
  m.fps = rig.fps;
  if (!q.lossless) {
    m.grid = grid;
    m.rotation_bits = q.rotation_bits, m.weight_bits = q.weight_bits;
    m.bone_rotation_bits.assign(precision.rotation_bits.begin(), precision.rotation_bits.end());
    m.bone_translation_shifts.assign(precision.translation_shift.begin(), precision.translation_shift.end());
  } else {
    m.grid.step = 0, m.grid.bits = 0;
  }
  m.translation_step = translation_step;
  m.source_name = rig.source_name, m.encoder_settings = rig.encoder_settings;
  m.clips = rig.clip_list();
  sections[kMeta] = meta_bytes(m);
  sinks[kMeta].without_stage = sections[kMeta].size();
  if (without_stage)
    for (size_t i = 0; i < kSectionCount; ++i) (*without_stage)[i] = sinks[i].without_stage;
  return assemble(sections);
}

}  // namespace

Result<std::vector<uint8_t>> encode_rig_file(const Rig& rig, const RigQuantization& q) {
  auto cache = encode_cache(rig, q.lossless);
  if (!cache) return cache.error();
  return encode_with_cache(rig, q, *cache);
}

namespace {

// Encodes `rig` with out.quantization, loads the bytes back as the runtime would, and measures
// them against `animation`: out.bytes and out.stored.
Status store_and_measure(const Rig& rig, const MeshAnimation& animation, const EncodeCache& cache, BudgetedRigFile& out,
                         int threads = 1) {
  auto bytes = encode_with_cache(rig, out.quantization, cache, detail::kSearchZstdLevel);
  if (!bytes) return bytes.error();
  auto stored = load_rig(*bytes);
  if (!stored) return Error{"the encoded rig does not load back: " + stored.message()};
  auto e = rig_error_within(*stored, animation, -1, threads);
  if (!e) return e.error();
  out.bytes = std::move(*bytes);
  out.stored = **e;
  return {};
}

// The trials of the search that only ask whether a file beats the one kept: encodes `trial` with
// its quantization and measures it only when it is smaller than `smaller_than` bytes, and only as
// far as it takes to know whether its erms is within `limit` (rig_error_within). True, with
// trial.bytes and trial.stored, exactly when store_and_measure would give a smaller file within
// the limit; the search then keeps the same files as with full measurements, at a fraction of
// the reconstructions.
Result<bool> store_and_check(const Rig& rig, const MeshAnimation& animation, const EncodeCache& cache, BudgetedRigFile& trial,
                             double limit, size_t smaller_than, int threads) {
  auto bytes = encode_with_cache(rig, trial.quantization, cache, detail::kSearchZstdLevel);
  if (!bytes) return bytes.error();
  if (bytes->size() >= smaller_than) return false;
  auto stored = load_rig(*bytes);
  if (!stored) return Error{"the encoded rig does not load back: " + stored.message()};
  auto e = rig_error_within(*stored, animation, limit, threads);
  if (!e) return e.error();
  if (!*e) return false;
  trial.bytes = std::move(*bytes);
  trial.stored = **e;
  return true;
}

// The searches compare files at the search level; this writes the one kept at the final level
// (the same rig, bit for bit, in fewer bytes) and records its section sizes.
Status finish(const Rig& rig, const EncodeCache& cache, BudgetedRigFile& out) {
  std::array<size_t, kSectionCount> without{};
  auto bytes = encode_with_cache(rig, out.quantization, cache, detail::kFinalZstdLevel, &without);
  if (!bytes) return bytes.error();
  out.bytes = std::move(*bytes);
  auto info = inspect_rig_file(out.bytes);
  if (!info) return Error{"internal: " + info.message()};
  out.sections.clear();
  for (size_t s = 0; s < kSectionCount; ++s) out.sections.push_back({info->sections[s].tag, info->sections[s].bytes, without[s]});
  return {};
}

}  // namespace

Result<BudgetedRigFile> encode_rig_file_within_budget(const Rig& rig, const MeshAnimation& animation, double budget,
                                                      const RigQuantization& start) {
  auto reference = rig_error(rig, animation);
  if (!reference) return reference.error();
  auto cache = encode_cache(rig, start.lossless);
  if (!cache) return cache.error();
  BudgetedRigFile out;
  out.float_erms = reference->erms;
  out.quantization = start;
  for (;;) {
    if (Status st = store_and_measure(rig, animation, *cache, out); !st) return Error{st.message()};
    RigQuantization& q = out.quantization;
    const bool at_limit = q.rotation_bits >= 16 && q.weight_bits >= 16 && q.position_tolerance < 1e-7;
    if (q.lossless || out.stored.erms <= (1 + budget) * out.float_erms || out.tightenings >= 6 || at_limit) {
      if (Status st = finish(rig, *cache, out); !st) return Error{st.message()};
      return out;
    }
    q.position_tolerance /= 2;
    q.translation_tolerance /= 2;
    q.rotation_bits = std::min(16, q.rotation_bits + 1);
    q.weight_bits = std::min(16, q.weight_bits + 1);
    ++out.tightenings;
  }
}

RigQuantization quantization_level(int level) {
  // position tolerance, rotation bits, translation tolerance, weight bits; coarsest first.
  static constexpr struct {
    double position;
    int rotation;
    double translation;
    int weight;
  } kLadder[kQuantizationLevels] = {{4e-4, 10, 3e-4, 6},   {3e-4, 10, 2.5e-4, 7}, {2.5e-4, 10, 2e-4, 7},
                                    {2e-4, 11, 2e-4, 7},   {2e-4, 12, 2e-4, 8},   {1e-4, 13, 1e-4, 9},
                                    {5e-5, 14, 5e-5, 10},  {2.5e-5, 15, 2.5e-5, 12}, {1e-5, 16, 1e-5, 14}};
  const auto& l = kLadder[std::clamp(level, 0, kQuantizationLevels - 1)];
  RigQuantization q;
  q.position_tolerance = l.position, q.rotation_bits = l.rotation, q.translation_tolerance = l.translation, q.weight_bits = l.weight;
  return q;
}

namespace {

// The search of encode_rig_file_smallest_within_budget, without the final encode (finish), with the
// tracks' layout chosen where the ladder's walk stops or, with `layout`, that one throughout.
Status smallest_within_budget(const Rig& rig, const MeshAnimation& animation, const EncodeCache& cache, double budget,
                              std::optional<bool> layout, int threads, LadderRigFile& out) {
  const double limit = (1 + budget) * out.float_erms;
  for (int level = 0; level < kQuantizationLevels; ++level) {
    out.quantization = quantization_level(level);
    if (layout) out.quantization.per_bone_tracks = *layout;
    out.level = level;
    out.tightenings = level;
    // Below the finest level a failing file only has to be seen to fail; the finest is kept
    // whatever it measures, so it is measured in full.
    if (level + 1 < kQuantizationLevels) {
      auto passes = store_and_check(rig, animation, cache, out, limit, std::numeric_limits<size_t>::max(), threads);
      if (!passes) return Error{passes.message()};
      if (*passes) break;
      continue;
    }
    if (Status st = store_and_measure(rig, animation, cache, out, threads); !st) return st;
    if (out.stored.erms <= limit) break;
  }
  // The tracks' layout, per bone (the ladder's) or uniform, is chosen here, at the level the walk
  // stopped at: the per-bone precision spends bits where a bone's error shows most, which zstd does
  // not always repay (a bone that moves less than its step costs almost nothing at any precision).
  // Where the walk found no level within the budget (a rig near the input's own precision, at the
  // finest level), the budget is taken from the lower erms of the two.
  if (!layout) {
    LadderRigFile uniform = out;
    uniform.quantization.per_bone_tracks = false;
    if (Status st = store_and_measure(rig, animation, cache, uniform, threads); !st) return st;
    const double bound =
        out.stored.erms <= limit ? limit : std::max(limit, (1 + budget) * std::min(out.stored.erms, uniform.stored.erms));
    if (uniform.stored.erms <= bound && (!(out.stored.erms <= bound) || uniform.bytes.size() < out.bytes.size()))
      out = std::move(uniform);
  }
  if (!(out.stored.erms <= limit)) return {};
  const bool per_bone = out.quantization.per_bone_tracks;
  // The ladder moves every quantity together; the level below may fail the budget for one of
  // them only: try it with each quantity in turn taken from the passing level.
  if (out.level > 0) {
    RigQuantization below = quantization_level(out.level - 1);
    below.per_bone_tracks = per_bone;
    const RigQuantization pass = out.quantization;
    const LadderRigFile passing = out;
    for (int which = 0; which < 4; ++which) {
      LadderRigFile trial = passing;
      trial.quantization = below;
      switch (which) {
        case 0: trial.quantization.weight_bits = pass.weight_bits; break;
        case 1: trial.quantization.rotation_bits = pass.rotation_bits; break;
        case 2: trial.quantization.position_tolerance = pass.position_tolerance; break;
        default: trial.quantization.translation_tolerance = pass.translation_tolerance; break;
      }
      auto passes = store_and_check(rig, animation, cache, trial, limit, out.bytes.size(), threads);
      if (!passes) return Error{passes.message()};
      if (*passes) out = std::move(trial), out.loosenings = 1;
    }
  }
  // Then loosen one quantity at a time, a step coarser, while the file shrinks and stays within
  // the budget.
  auto coarser = [](RigQuantization q, int which) {
    switch (which) {
      case 0: q.weight_bits = std::max(4, q.weight_bits - 1); break;
      case 1: q.rotation_bits = std::max(8, q.rotation_bits - 1); break;
      case 2: q.position_tolerance *= 1.25; break;
      default: q.translation_tolerance *= 1.25; break;
    }
    return q;
  };
  for (bool improved = true; improved;) {
    improved = false;
    for (int which = 0; which < 4; ++which) {
      LadderRigFile trial = out;
      trial.quantization = coarser(out.quantization, which);
      auto passes = store_and_check(rig, animation, cache, trial, limit, out.bytes.size(), threads);
      if (!passes) return Error{passes.message()};
      if (*passes) {
        out = std::move(trial);
        ++out.loosenings;
        improved = true;
      }
    }
  }
  return {};
}

}  // namespace

Result<LadderRigFile> encode_rig_file_smallest_within_budget(const Rig& rig, const MeshAnimation& animation, double budget,
                                                             bool search_both_layouts, int threads) {
  auto reference = rig_error_within(rig, animation, -1, threads);
  if (!reference) return reference.error();
  auto cache = encode_cache(rig, false);
  if (!cache) return cache.error();
  LadderRigFile out;
  out.float_erms = (*reference)->erms;
  if (!search_both_layouts) {
    if (Status st = smallest_within_budget(rig, animation, *cache, budget, std::nullopt, threads, out); !st) return Error{st.message()};
  } else {
    // The whole search once per layout, and the one search, whose layout is chosen where its walk
    // stops and can end smaller than either: the smallest file within the budget (where none
    // meets it, within the budget of the lowest erms of the three).
    LadderRigFile per_bone = out, uniform = out;
    if (Status st = smallest_within_budget(rig, animation, *cache, budget, std::nullopt, threads, out); !st) return Error{st.message()};
    if (Status st = smallest_within_budget(rig, animation, *cache, budget, true, threads, per_bone); !st) return Error{st.message()};
    if (Status st = smallest_within_budget(rig, animation, *cache, budget, false, threads, uniform); !st) return Error{st.message()};
    const double limit = (1 + budget) * out.float_erms;
    const double lowest = std::min({out.stored.erms, per_bone.stored.erms, uniform.stored.erms});
    const double bound = lowest <= limit ? limit : (1 + budget) * lowest;
    // Compared as the files written (the search compares at a faster zstd level, whose order the
    // written files need not keep).
    for (LadderRigFile* f : {&out, &per_bone, &uniform})
      if (Status st = finish(rig, *cache, *f); !st) return Error{st.message()};
    for (LadderRigFile* other : {&per_bone, &uniform})
      if (other->stored.erms <= bound && (!(out.stored.erms <= bound) || other->bytes.size() < out.bytes.size())) out = std::move(*other);
    return out;
  }
  if (Status st = finish(rig, *cache, out); !st) return Error{st.message()};
  return out;
}

Result<RigFileInfo> inspect_rig_file(std::span<const uint8_t> bytes) {
  auto parsed = parse_container(bytes);
  if (!parsed) return parsed.error();
  const Meta& m = parsed->meta;
  RigFileInfo info;
  info.version = parsed->version;
  info.file_bytes = bytes.size();
  for (size_t s = 0; s < section_count(parsed->version); ++s)
    info.sections.push_back({tag_text(tag_value(kTags[s])), uint32_t(parsed->sections[s].size())});
  info.vertices = m.V, info.triangles = m.T, info.bones = m.J, info.frames = m.F;
  info.fps = m.fps;
  info.source_name = m.source_name, info.encoder_settings = m.encoder_settings;
  info.lossless = m.flags & kFlagLossless;
  if (!info.lossless) {
    info.position_bits = m.grid.bits, info.position_step = m.grid.step;
    info.rotation_bits = m.rotation_bits, info.translation_step = m.translation_step;
    info.weight_bits = m.weight_bits;
    info.tracks_frame_major = m.flags & kFlagFrameMajor;
    info.bone_rotation_bits.assign(m.bone_rotation_bits.begin(), m.bone_rotation_bits.end());
    info.bone_translation_shifts.assign(m.bone_translation_shifts.begin(), m.bone_translation_shifts.end());
  }
  info.clips = clip_table(m.clips, m.source_name, m.fps, m.F);
  return info;
}

Status load_rig_into(std::span<const uint8_t> bytes, Rig& rig) {
  auto parsed = parse_container(bytes);
  if (!parsed) return parsed.error();
  scratch().order.clear();  // filled by this load's positions, if they are in traversal order
  scratch().twins.clear();  // and the twins, by version 6's
  const Meta& m = parsed->meta;
  rig.fps = m.fps;
  rig.clips = m.clips;
  rig.source_name = m.source_name;
  rig.encoder_settings = m.encoder_settings;
  // The skeleton first (the tracks need parents and joints to rebuild the global form), the
  // triangles before the positions (which are predicted across them).
  using Decoder = Status (*)(std::span<const uint8_t>, const Meta&, Rig&);
  const std::pair<Decoder, SectionIndex> steps[] = {
      {decode_skeleton, kSkel}, {decode_triangles, kTris}, {decode_positions, kVpos}, {decode_skin, kSkin}, {decode_tracks, kTrak},
      {decode_source, kSrce}};
  for (auto [decode, s] : steps)
    if (Status st = decode(parsed->sections[s], m, rig); !st) return Error{st.message()};
  // The quantized decoders build a valid rig by construction (and check every index they read);
  // lossless sections hold floats verbatim, so those are checked whole.
  if (m.flags & kFlagLossless)
    if (Status st = validate_rig(rig); !st) return Error{"decoded rig is invalid: " + st.message()};
  return {};
}

Result<std::vector<uint8_t>> add_clips_to_rig_file(std::span<const uint8_t> file, std::span<const Clip> clips,
                                                   std::span<const float> rotations, std::span<const float> translations) {
  auto parsed = parse_container(file);
  if (!parsed) return parsed.error();
  if (parsed->version < 7) {
    // Rewrite it in version 7 with the quantization it states, then add to that.
    auto rig = load_rig(file);
    if (!rig) return rig.error();
    const Meta& m = parsed->meta;
    RigQuantization q;
    q.lossless = m.flags & kFlagLossless;
    if (!q.lossless) {
      const double d = bounding_box_diagonal(rig->rest_positions);
      q.position_tolerance = m.grid.step / (2 * d), q.translation_tolerance = m.translation_step / (2 * d);
      q.rotation_bits = m.rotation_bits, q.weight_bits = m.weight_bits;
    }
    auto rewritten = encode_rig_file(*rig, q);
    if (!rewritten) return rewritten.error();
    return add_clips_to_rig_file(*rewritten, clips, rotations, translations);
  }
  Meta m = parsed->meta;
  const size_t J = m.J;
  size_t frames = 0;
  for (size_t c = 0; c < clips.size(); ++c) {
    if (clips[c].first_frame != frames) return Error{"the new clips do not lie back to back from frame 0"};
    frames += clips[c].frame_count;
  }
  if (clips.empty() || rotations.size() != 4 * frames * J || translations.size() != 3 * frames * J)
    return Error{"the new clips' tracks are not " + std::to_string(frames) + " frames of " + std::to_string(J) + " bones"};
  if (frames > 0xffffffffu - m.F) return Error{"too many frames"};
  // The tracks need the file's skeleton (parents, joints) to become local.
  Rig added;
  if (Status st = decode_skeleton(parsed->sections[kSkel], m, added); !st) return Error{st.message()};
  added.rotations.assign(rotations.begin(), rotations.end());
  added.translations.assign(translations.begin(), translations.end());
  if (!finite_all(added.rotations) || !finite_all(added.translations)) return Error{"a new track is not finite"};
  for (size_t n = 0; n < frames * J; ++n) {
    const float* q = &added.rotations[4 * n];
    if (std::fabs(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3] - 1.0f) > 1e-3f)
      return Error{"a new rotation is not a unit quaternion"};
  }
  StreamSink sink;
  Writer trak;
  trak.raw(parsed->sections[kTrak].data(), parsed->sections[kTrak].size());
  if (m.flags & kFlagLossless) {
    for (const Clip& c : clips) {
      trak.u8(1);
      put_stream(trak, sink, &added.rotations[4 * c.first_frame * J], c.frame_count * J, 16);
      put_stream(trak, sink, &added.translations[3 * c.first_frame * J], c.frame_count * J, 12);
    }
  } else {
    // The file's translation step must hold the new clips' local translations.
    std::vector<float> l_rot(4 * J), l_trans(3 * J);
    double max_abs = 0;
    for (size_t k = 0; k < frames; ++k) {
      global_to_local<float>(added.parents, added.joints, std::span(&added.rotations[4 * k * J], 4 * J),
                             std::span(&added.translations[3 * k * J], 3 * J), l_rot, l_trans);
      for (float v : l_trans) max_abs = std::max(max_abs, double(std::fabs(v)));
    }
    if (max_abs / m.translation_step > 2147483647.0 / 2)
      return Error{"a new clip moves a bone farther than the file's translation step can store"};
    // The new clips at the precision the file states per bone (version 9); a version 8 file states
    // none, and its new clips take the allocation of track_precision.h from the file's rest
    // positions, skin and settings, which then becomes the file's table.
    TrackPrecision p;
    p.translation_unit = m.translation_step;
    if (m.bone_rotation_bits.size() == J) {
      p.rotation_bits.assign(m.bone_rotation_bits.begin(), m.bone_rotation_bits.end());
      p.translation_shift.assign(m.bone_translation_shifts.begin(), m.bone_translation_shifts.end());
    } else {
      auto stored = load_rig(file);
      if (!stored) return stored.error();
      added.rest_positions = std::move(stored->rest_positions);
      added.skin_bones = std::move(stored->skin_bones);
      added.skin_weights = std::move(stored->skin_weights);
      p = track_precision(added, m.rotation_bits, m.translation_step, 0.0);
      m.bone_rotation_bits.assign(p.rotation_bits.begin(), p.rotation_bits.end());
      m.bone_translation_shifts.assign(p.translation_shift.begin(), p.translation_shift.end());
    }
    const QuantizedTracks t = quantize_tracks(added, p);
    for (const Clip& c : clips) put_clip_tracks(trak, sink, t, c.first_frame, c.frame_count, J);
  }
  for (Clip c : clips) {
    c.first_frame += m.F;
    m.clips.push_back(std::move(c));
  }
  m.F += uint32_t(frames);
  std::array<std::vector<uint8_t>, kSectionCount> sections;
  for (size_t s = 0; s < kSectionCount; ++s) sections[s].assign(parsed->sections[s].begin(), parsed->sections[s].end());
  if (parsed->version < 8) {
    StreamSink none;
    sections[kSrce] = encode_source({}, none);
  }
  sections[kMeta] = meta_bytes(m);
  sections[kTrak] = std::move(trak.bytes);
  auto out = assemble(sections);
  if (!out) return out.error();
  if (auto check = load_rig(*out); !check) return Error{"internal: the file with the new clips does not load: " + check.message()};
  return out;
}

Result<Rig> load_rig(std::span<const uint8_t> bytes) {
  Rig rig;
  if (Status st = load_rig_into(bytes, rig); !st) return Error{st.message()};
  return rig;
}

Status write_rig_file(const std::string& path, const Rig& rig, const RigQuantization& quantization) {
  auto bytes = encode_rig_file(rig, quantization);
  if (!bytes) return Error{path + ": " + bytes.message()};
  return write_file_atomic(path, *bytes);
}

Result<Rig> read_rig_file(const std::string& path) {
  auto text = read_file(path);
  if (!text) return text.error();
  auto rig = load_rig(std::span(reinterpret_cast<const uint8_t*>(text->data()), text->size()));
  if (!rig) return Error{path + ": " + rig.message()};
  return rig;
}

}  // namespace ossify
