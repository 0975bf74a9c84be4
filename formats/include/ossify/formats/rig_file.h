// The .oss rig file (docs/DESIGN.md §6, the byte layout in docs/rig_file.md).
//
// A little-endian container: a 24-byte header (magic "OSSR", format version, section count, a
// CRC-32 over header and section table, the file size), a table of sections (tag, offset, size,
// CRC-32), then the sections back to back. Everything is validated before any of it is used:
// truncated data, trailing data, an unknown version, a wrong checksum or an inconsistent section is
// rejected with a reason, as an Error value.
//
// Sections: META (counts, fps, quantization, names), VPOS (rest positions), TRIS (triangles), SKIN
// (up to 4 bone indices and unorm16 weights per vertex), SKEL (parents, joints, names), TRAK (one
// track per bone, local to its parent). Quantized streams go through meshoptimizer's vertex codec
// v0 and the triangles through its index codec, then (version 6) through zstd where that is smaller.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "ossify/formats/metrics.h"
#include "ossify/formats/result.h"
#include "ossify/formats/rig.h"

namespace ossify {

// The format version this library writes. Loaders accept every version in
// [kRigFileOldestVersion, kRigFileVersion]; any change to the bytes bumps kRigFileVersion.
// Version 2 predicts the quantized rest positions across the triangles (VPOS gains a mode byte).
// Version 3 stores the quantized skin in the same traversal order as the positions.
// Version 4 stores the position residuals as running byte sums (VPOS mode 3), and weights of at
// most 8 bits in one byte each.
// Version 5 predicts each vertex's weights from the vertices its position was predicted from.
// Version 6 adds the entropy stage (each stream in the smallest of five codings, zstd among them),
// renumbers the vertices for the triangles and stores the renumbering (TRIS mode 2), and may
// store SKEL as one zstd frame.
// Version 7 ends META with a clip table and stores each clip's tracks on their own (TRAK).
// Version 8 adds a seventh section, SRCE: the source link (source_link.h).
// Version 9 ends META with each bone's track precision (track_precision.h) in quantized files.
inline constexpr uint32_t kRigFileVersion = 9;
inline constexpr uint32_t kRigFileOldestVersion = 1;

// How a rig is quantized on its way into the file. Tolerances are relative to d, the diagonal of the
// rest mesh's bounding box, and bound the error of each stored coordinate. The defaults are
// quantization_level(4); `ossify encode -o` picks the level from the error budget instead.
struct RigQuantization {
  // float32 everywhere and global tracks stored as they are: load_rig returns the rig bit for bit.
  bool lossless = false;
  // Rest positions: fixed point over the bounding box with step 2·tolerance·d, at most 16 bits.
  double position_tolerance = 2e-4;
  // Local rotations through meshopt_encodeFilterQuat: bits per component, 4..16.
  int rotation_bits = 12;
  // Local translations: fixed point with step 2·tolerance·d.
  double translation_tolerance = 2e-4;
  // The two above are the settings of the bones of mean lever arm and weight or more; a smaller
  // bone is stored coarser, by its share of the error (track_precision.h). false: every bone takes
  // them as they are.
  bool per_bone_tracks = true;
  // Skin weights: each vertex's weights are rounded to multiples of 1/(2^bits − 1), 1..16 bits,
  // then stored as unorm16 that sum exactly to 65535.
  int weight_bits = 8;
};

// What a file states about itself; filled by inspect_rig_file without decoding the payload.
struct RigFileInfo {
  struct Section {
    std::string tag;  // four characters, for example "TRAK"
    uint32_t bytes = 0;
  };
  uint32_t version = 0;
  size_t file_bytes = 0;
  std::vector<Section> sections;  // in file order
  size_t vertices = 0, triangles = 0, bones = 0, frames = 0;
  float fps = 0;
  std::string source_name, encoder_settings;
  // Quantization as stored. For a lossless file only `lossless` is meaningful.
  bool lossless = false;
  int position_bits = 0;     // bits per rest-position coordinate
  float position_step = 0;   // scene units; the error bound per coordinate is step / 2
  int rotation_bits = 0;
  float translation_step = 0;
  int weight_bits = 0;
  bool tracks_frame_major = false;  // the track layout the writer measured to be smaller (before version 7)
  // Version 9, quantized: each bone's rotation bits (at most rotation_bits) and translation step
  // (translation_step · 2^shift), the coarsest any clip stores it at. Empty before version 9.
  std::vector<int> bone_rotation_bits, bone_translation_shifts;
  std::vector<Clip> clips;          // the clip table (version 7), or the one clip of every frame
};

// Checks that `rig` can be stored: consistent sizes, at least one vertex, triangle, bone and frame,
// triangle indices < V, bone indices < J, topological parents, finite values, unit quaternions
// within 1e-3. The error says what is wrong.
Status validate_rig(const Rig& rig);

// Serialises `rig`. Deterministic: the same rig and settings give the same bytes. Fails when
// validate_rig fails or a setting is out of range.
Result<std::vector<uint8_t>> encode_rig_file(const Rig& rig, const RigQuantization& quantization = {});

// The stored file for an error budget: encodes with `start`, loads it back, and measures it against
// `animation`; while the stored rig's erms exceeds (1 + budget) times the float rig's, every
// setting is tightened (tolerances halved, bits + 1) and the rig encoded again, at most 6 times.
// Lossless `start` is returned as is. Fails when the rig does not match the animation.
// One section's size as stored, and as it would be without the entropy stage (every stream
// through meshoptimizer's codecs alone, SKEL plain): what the stage saves, section by section.
struct RigSectionSize {
  std::string tag;  // four characters, in file order
  size_t bytes = 0;
  size_t without_entropy_stage = 0;
};

struct BudgetedRigFile {
  std::vector<uint8_t> bytes;
  std::vector<RigSectionSize> sections;  // of `bytes`
  RigQuantization quantization;  // the settings that met the budget (or the tightest tried)
  double float_erms = 0;
  ErrorMetrics stored;  // of the file, loaded back, against the animation
  int tightenings = 0;  // settings tried after the first
};
struct MeshAnimation;
Result<BudgetedRigFile> encode_rig_file_within_budget(const Rig& rig, const MeshAnimation& animation, double budget,
                                                      const RigQuantization& start);

// The quantization ladder, coarsest first: level 0 is small and lossy, each level after it finer
// (tolerances down, bits up); kQuantizationLevels − 1 is finer than any rig needs.
inline constexpr int kQuantizationLevels = 9;
RigQuantization quantization_level(int level);

// The smallest file within the budget: walks the ladder from level 0 and stops at the first level
// whose stored rig's erms is within (1 + budget) of the float rig's (or at the last level). There
// it measures the tracks per bone (the ladder's settings) and uniform (per_bone_tracks false) and
// goes on with the smaller (where no level meets the budget: the smaller within the budget of the
// lower erms). From there it tries the level below with each quantity in turn taken from the
// passing level, then loosens one quantity at a time (weight bits, rotation bits, position and
// translation tolerances, one step each) while the file shrinks and stays within the budget.
// `search_both_layouts` also runs the whole search once per layout and keeps the smallest of the
// three: the layout that is smaller where the walk stops is not always the smaller after the
// loosening (up to 4% on the rows of docs/results.md), for about three times the search's time. `level` says where
// the ladder stopped, `loosenings` how many single-quantity changes were kept after it. The
// stored rigs are measured on `threads` threads (0: every core); the file is the same at any count.
struct LadderRigFile : BudgetedRigFile {
  int level = 0;
  int loosenings = 0;
};
Result<LadderRigFile> encode_rig_file_smallest_within_budget(const Rig& rig, const MeshAnimation& animation,
                                                             double budget = 0.02, bool search_both_layouts = false,
                                                             int threads = 0);

// `file` with `clips` added after its own clips, for a character's animations made after its rig
// (`ossify add-clip`). `rotations` (F' x J x 4) and `translations` (F' x J x 3) are the new clips'
// global tracks, F' = their frames, and `clips` lies back to back from frame 0 of them. They are
// quantized with the file's own settings and appended; every other byte of the sections stays as
// it was (META gains the clips and their frames), so the mesh, the skin, the skeleton and the old
// clips' tracks are bit for bit the file's. A file before version 7 is first rewritten in version
// 7 with the quantization it states. Errors: the file does not load, the tracks do not match the
// clips or the bone count, a new bone moves farther than the file's translation step can hold.
Result<std::vector<uint8_t>> add_clips_to_rig_file(std::span<const uint8_t> file, std::span<const Clip> clips,
                                                   std::span<const float> rotations, std::span<const float> translations);

// Validates the header, section table, checksums and META of `bytes` and describes the file.
Result<RigFileInfo> inspect_rig_file(std::span<const uint8_t> bytes);

// Validates and decodes a whole file. Global tracks are rebuilt from the stored local tracks. Any
// byte sequence gives either a Rig that passes validate_rig or an Error; it never crashes.
Result<Rig> load_rig(std::span<const uint8_t> bytes);

// load_rig into a caller-owned Rig, reusing its vectors' capacity: a game that streams many rigs
// through one Rig allocates only when a rig is larger than any before it. On failure `rig` holds
// unspecified (but destructible) contents.
Status load_rig_into(std::span<const uint8_t> bytes, Rig& rig);

// encode_rig_file, then an atomic write (temporary file and rename). Errors name `path`.
Status write_rig_file(const std::string& path, const Rig& rig, const RigQuantization& quantization = {});

// Reads and loads `path`; errors name it.
Result<Rig> read_rig_file(const std::string& path);

}  // namespace ossify
