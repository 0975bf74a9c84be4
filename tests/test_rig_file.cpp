// The .oss rig file: round trips, the stated quantization bounds, the frozen v1 bytes, and
// rejection of truncated and corrupted files.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "golden_rig_v1.h"
#include "golden_rig_v2.h"
#include "golden_rig_v3.h"
#include "golden_rig_v4.h"
#include "golden_rig_v5.h"
#include "golden_rig_v6.h"
#include "golden_rig_v7.h"
#include "golden_rig_v8.h"
#include "golden_rig_v9.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/crc32.h"
#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/rig_file.h"
#include "ossify/formats/rig_reconstruction.h"
#include "ossify/formats/track_precision.h"
#include "rig_bytes.h"
#include "rig_fixture.h"
#include "test_support.h"

namespace ossify {
namespace {

std::span<const uint8_t> as_bytes(const char* s) { return {reinterpret_cast<const uint8_t*>(s), std::strlen(s)}; }

TEST(Crc32, MatchesTheZlibCheckValue) {
  EXPECT_EQ(crc32(as_bytes("123456789")), 0xCBF43926u);
  EXPECT_EQ(crc32({}), 0u);
  // In pieces, across the 8-byte fast path.
  const char* text = "The quick brown fox jumps over the lazy dog";
  const auto all = as_bytes(text);
  EXPECT_EQ(crc32(all), 0x414FA339u);
  EXPECT_EQ(crc32(all.subspan(13), crc32(all.subspan(0, 13))), 0x414FA339u);
}

TEST(RigFile, LosslessRoundTripIsExact) {
  const Rig rig = test::chain_rig();
  RigQuantization q;
  q.lossless = true;
  auto bytes = encode_rig_file(rig, q);
  ASSERT_TRUE(bytes) << bytes.message();
  auto back = load_rig(*bytes);
  ASSERT_TRUE(back) << back.message();
  EXPECT_EQ(back->rest_positions, rig.rest_positions);
  EXPECT_EQ(back->triangles, rig.triangles);
  EXPECT_EQ(back->skin_bones, rig.skin_bones);
  EXPECT_EQ(back->skin_weights, rig.skin_weights);
  EXPECT_EQ(back->parents, rig.parents);
  EXPECT_EQ(back->joints, rig.joints);
  EXPECT_EQ(back->bone_names, rig.bone_names);
  EXPECT_EQ(back->rotations, rig.rotations);
  EXPECT_EQ(back->translations, rig.translations);
  EXPECT_EQ(back->fps, rig.fps);
  EXPECT_EQ(back->source_name, rig.source_name);
  EXPECT_EQ(back->encoder_settings, rig.encoder_settings);
}

TEST(RigFile, WritingIsDeterministic) {
  const Rig rig = test::chain_rig();
  auto a = encode_rig_file(rig), b = encode_rig_file(rig);
  ASSERT_TRUE(a && b);
  EXPECT_EQ(*a, *b);
}

// Every decoded vertex stays within the error the file's stated quantization allows: rest
// positions within step/2 per coordinate, each bone's decoded global transform within its local
// quantization (error compensation keeps parents' errors from adding up), and weights within
// one quantization step.
// Weights of at most 8 bits are stored one byte each, wider ones in two: both widths.
class QuantizedBound : public ::testing::TestWithParam<int> {};
INSTANTIATE_TEST_SUITE_P(RigFile, QuantizedBound, ::testing::Values(7, 12));

TEST_P(QuantizedBound, DecodedErrorStaysWithinTheStatedQuantization) {
  const Rig rig = test::chain_rig(40, 6, 10);
  RigQuantization q;
  q.weight_bits = GetParam();
  auto bytes = encode_rig_file(rig, q);
  ASSERT_TRUE(bytes) << bytes.message();
  auto info = inspect_rig_file(*bytes);
  ASSERT_TRUE(info) << info.message();
  auto back = load_rig(*bytes);
  ASSERT_TRUE(back) << back.message();
  ASSERT_EQ(back->vertex_count(), rig.vertex_count());
  ASSERT_EQ(back->frame_count(), rig.frame_count());

  const float sp = info->position_step, st = info->translation_step;
  for (size_t n = 0; n < rig.rest_positions.size(); ++n)
    EXPECT_LE(std::fabs(back->rest_positions[n] - rig.rest_positions[n]), 0.5f * sp * 1.0001f) << "coordinate " << n;

  const double max_dw = 1.0 / double((1 << info->weight_bits) - 1) + 1.0 / 65535;
  for (size_t i = 0; i < rig.vertex_count(); ++i) {
    uint32_t sum16 = 0;
    for (int s = 0; s < 4; ++s) {
      const float w = back->skin_weights[4 * i + size_t(s)];
      sum16 += uint32_t(std::lround(double(w) * 65535));
      // Each bone's weight within a step of the original's (an influence that rounds to 0 goes).
      const float original = rig.skin_weights[4 * i + size_t(s)];
      if (original == 0) continue;
      float decoded = 0;
      for (int s2 = 0; s2 < 4; ++s2)
        if (back->skin_weights[4 * i + size_t(s2)] > 0 && back->skin_bones[4 * i + size_t(s2)] == rig.skin_bones[4 * i + size_t(s)])
          decoded += back->skin_weights[4 * i + size_t(s2)];
      EXPECT_NEAR(decoded, original, max_dw) << "vertex " << i << " bone " << rig.skin_bones[4 * i + size_t(s)];
    }
    EXPECT_EQ(sum16, 65535u) << "vertex " << i << ": quantized weights must sum to exactly 65535";
  }

  // Each bone's own precision (track_precision.h): the rotation filter keeps three components at
  // its bits, so its angle error is at most twice the quaternion's component error over the three
  // stored components, plus the int16 rounding; its translation step is the unit times 2^shift.
  const size_t J = rig.bone_count(), V = rig.vertex_count();
  // The file states them (version 9), as track_precision allots them.
  const TrackPrecision precision = track_precision(rig, info->rotation_bits, st, 0.0, q.per_bone_tracks);
  ASSERT_EQ(info->bone_rotation_bits.size(), J);
  EXPECT_EQ(info->bone_rotation_bits, precision.rotation_bits);
  EXPECT_EQ(info->bone_translation_shifts, precision.translation_shift);
  std::vector<double> theta(J), step(J);
  for (size_t j = 0; j < J; ++j) {
    const double comp = 0.70711 / double((1 << (info->bone_rotation_bits[j] - 1)) - 1) + 1.0 / 32767;
    theta[j] = 2 * std::sqrt(3.0) * comp;
    step[j] = std::ldexp(double(st), info->bone_translation_shifts[j]);
  }
  std::vector<float> a(3 * V), b(3 * V);
  for (size_t k = 0; k < rig.frame_count(); ++k) {
    reconstruct_frame(rig, k, a);
    reconstruct_frame(*back, k, b);
    for (size_t i = 0; i < V; ++i) {
      const float* p = &rig.rest_positions[3 * i];
      double bound = std::sqrt(3.0) * 0.5 * sp;  // the rest position
      double spread = 0;  // how far apart the vertex's bones carry it: what a weight error costs
      for (int s = 0; s < 4; ++s) {
        const float w = rig.skin_weights[4 * i + size_t(s)];
        if (w == 0) continue;
        const size_t j = rig.skin_bones[4 * i + size_t(s)];
        const float* jt = &rig.joints[3 * j];
        const double r = std::hypot(p[0] - jt[0], p[1] - jt[1], p[2] - jt[2]);
        bound += w * (std::sqrt(3.0) * 0.5 * step[j] + theta[j] * r);
        for (int s2 = 0; s2 < 4; ++s2) {
          if (rig.skin_weights[4 * i + size_t(s2)] == 0) continue;
          const size_t j2 = rig.skin_bones[4 * i + size_t(s2)];
          float y1[3], y2[3];
          const float* q1 = &rig.rotations[4 * (k * J + j)];
          const float* q2 = &rig.rotations[4 * (k * J + j2)];
          quat_rotate(QuatT<float>{q1[0], q1[1], q1[2], q1[3]}, p, y1);
          quat_rotate(QuatT<float>{q2[0], q2[1], q2[2], q2[3]}, p, y2);
          double d2 = 0;
          for (int c = 0; c < 3; ++c) {
            const double d = (y1[c] + rig.translations[3 * (k * J + j) + size_t(c)]) -
                             (y2[c] + rig.translations[3 * (k * J + j2) + size_t(c)]);
            d2 += d * d;
          }
          spread = std::max(spread, std::sqrt(d2));
        }
      }
      bound += 4 * max_dw * spread + 1e-5;
      const double err = std::hypot(a[3 * i] - b[3 * i], a[3 * i + 1] - b[3 * i + 1], a[3 * i + 2] - b[3 * i + 2]);
      EXPECT_LE(err, bound) << "vertex " << i << " frame " << k;
    }
  }
}

TEST(RigFile, InspectReportsSectionsAndQuantization) {
  const Rig rig = test::chain_rig();
  auto bytes = encode_rig_file(rig);
  ASSERT_TRUE(bytes);
  auto info = inspect_rig_file(*bytes);
  ASSERT_TRUE(info) << info.message();
  EXPECT_EQ(info->version, kRigFileVersion);
  EXPECT_EQ(info->file_bytes, bytes->size());
  EXPECT_EQ(info->bones, rig.bone_count());
  EXPECT_EQ(info->frames, rig.frame_count());
  EXPECT_EQ(info->vertices, rig.vertex_count());
  EXPECT_EQ(info->triangles, rig.triangle_count());
  EXPECT_EQ(info->source_name, "chain");
  size_t total = 24;
  std::string tags;
  for (auto& s : info->sections) total += 16 + s.bytes, tags += s.tag + " ";
  EXPECT_EQ(total, bytes->size());
  EXPECT_EQ(tags, "META VPOS TRIS SKIN SKEL TRAK SRCE ");
  EXPECT_FALSE(info->lossless);
  EXPECT_GE(info->position_bits, 1);
  EXPECT_LE(info->position_bits, 16);
  EXPECT_GT(info->position_step, 0);
}

TEST(RigFile, RejectsRigsThatCannotBeStored) {
  Rig rig = test::chain_rig();
  rig.parents[1] = 3;  // a parent after its child
  auto bytes = encode_rig_file(rig);
  ASSERT_FALSE(bytes);
  EXPECT_NE(bytes.message().find("parent"), std::string::npos) << bytes.message();
  rig = test::chain_rig();
  rig.skin_weights[0] = 2.0f;
  EXPECT_FALSE(encode_rig_file(rig));
}

// The current version's bytes of a tiny rig, frozen. If this fails, the format changed: bump
// kRigFileVersion, keep loading the older versions, and freeze the new bytes beside these.
TEST(RigFileGolden, CurrentVersionBytesAreFrozen) {
  static_assert(kRigFileVersion == 9, "freeze the new version's bytes in a golden_rig_vN.h");
  const Rig rig = test::chain_rig(4, 2, 2);
  auto bytes = encode_rig_file(rig);
  ASSERT_TRUE(bytes);
  const std::vector<uint8_t> golden(std::begin(test::kGoldenRigV9), std::end(test::kGoldenRigV9));
  if (std::getenv("OSSIFY_PRINT_GOLDEN")) {
    for (size_t n = 0; n < bytes->size(); ++n) std::printf("0x%02x,%s", (*bytes)[n], n % 16 == 15 ? "\n" : " ");
    std::printf("\n");
  }
  EXPECT_EQ(*bytes, golden) << "the writer no longer produces the frozen version-9 bytes";
}

// The same for a rig with version 6's twins, skin copies and a scrambled vertex order.
TEST(RigFileGolden, CurrentVersionBytesOfASeamedRigAreFrozen) {
  static_assert(kRigFileVersion == 9, "freeze the new version's bytes in a golden_rig_vN.h");
  auto bytes = encode_rig_file(test::seamed_rig());
  ASSERT_TRUE(bytes);
  const std::vector<uint8_t> golden(std::begin(test::kGoldenRigV9Seamed), std::end(test::kGoldenRigV9Seamed));
  if (std::getenv("OSSIFY_PRINT_GOLDEN")) {
    for (size_t n = 0; n < bytes->size(); ++n) std::printf("0x%02x,%s", (*bytes)[n], n % 16 == 15 ? "\n" : " ");
    std::printf("\n");
  }
  EXPECT_EQ(*bytes, golden) << "the writer no longer produces the frozen version-9 bytes of the seamed rig";
}

// Every version ever written still loads, and gives the rig it was written from.
void expect_golden_loads(std::span<const uint8_t> golden, uint32_t version) {
  auto info = inspect_rig_file(golden);
  ASSERT_TRUE(info) << info.message();
  EXPECT_EQ(info->version, version);
  auto rig = load_rig(golden);
  ASSERT_TRUE(rig) << rig.message();
  const Rig expected = test::chain_rig(4, 2, 2);
  EXPECT_EQ(rig->parents, expected.parents);
  EXPECT_EQ(rig->bone_names, expected.bone_names);
  EXPECT_EQ(rig->vertex_count(), 8u);
  EXPECT_EQ(rig->frame_count(), 2u);
  for (size_t n = 0; n < expected.rest_positions.size(); ++n) EXPECT_NEAR(rig->rest_positions[n], expected.rest_positions[n], 1e-3);
  for (size_t n = 0; n < expected.translations.size(); ++n) EXPECT_NEAR(rig->translations[n], expected.translations[n], 2e-3);
  for (size_t n = 0; n < expected.skin_weights.size(); ++n) EXPECT_NEAR(rig->skin_weights[n], expected.skin_weights[n], 5e-3);
}

TEST(RigFileGolden, VersionOneFileStillLoads) { expect_golden_loads(test::kGoldenRigV1, 1); }
TEST(RigFileGolden, VersionTwoFileStillLoads) { expect_golden_loads(test::kGoldenRigV2, 2); }
TEST(RigFileGolden, VersionThreeFileStillLoads) { expect_golden_loads(test::kGoldenRigV3, 3); }
TEST(RigFileGolden, VersionFourFileStillLoads) { expect_golden_loads(test::kGoldenRigV4, 4); }
TEST(RigFileGolden, VersionFiveFileStillLoads) { expect_golden_loads(test::kGoldenRigV5, 5); }
TEST(RigFileGolden, VersionSixFileStillLoads) { expect_golden_loads(test::kGoldenRigV6, 6); }
TEST(RigFileGolden, VersionSevenFileStillLoads) { expect_golden_loads(test::kGoldenRigV7, 7); }
TEST(RigFileGolden, VersionEightFileStillLoads) { expect_golden_loads(test::kGoldenRigV8, 8); }
TEST(RigFileGolden, VersionNineFileLoads) { expect_golden_loads(test::kGoldenRigV9, 9); }

// The seamed rig's version-7 file loads without a source link; version 8's keeps it exactly.
TEST(RigFileGolden, SourceLinkIsKeptFromVersionEight) {
  auto old = load_rig(test::kGoldenRigV7Seamed);
  ASSERT_TRUE(old) << old.message();
  EXPECT_TRUE(old->source.empty());
  auto rig = load_rig(test::kGoldenRigV8Seamed);
  ASSERT_TRUE(rig) << rig.message();
  EXPECT_EQ(rig->source, test::seamed_rig().source);
}

// The seamed rig's version-6 file still loads to the rig it was written from.
TEST(RigFileGolden, VersionSixSeamedFileStillLoads) {
  auto rig = load_rig(test::kGoldenRigV6Seamed);
  ASSERT_TRUE(rig) << rig.message();
  const Rig expected = test::seamed_rig();
  ASSERT_EQ(rig->vertex_count(), expected.vertex_count());
  for (size_t n = 0; n < expected.rest_positions.size(); ++n) EXPECT_NEAR(rig->rest_positions[n], expected.rest_positions[n], 1e-3);
  for (size_t n = 0; n < expected.skin_weights.size(); ++n) EXPECT_NEAR(rig->skin_weights[n], expected.skin_weights[n], 5e-3);
  EXPECT_EQ(rig->clip_list().size(), 1u);
  EXPECT_EQ(rig->clip_list()[0].name, "seamed chain") << "an old file is one clip named after its source";
}

TEST(RigFileBadBytes, EveryTruncationIsRejected) {
  for (const Rig& rig : {test::chain_rig(), test::seamed_rig()})
    for (bool lossless : {false, true}) {
      RigQuantization q;
      q.lossless = lossless;
      auto bytes = encode_rig_file(rig, q);
      ASSERT_TRUE(bytes);
      for (size_t n = 0; n < bytes->size(); ++n) {
        auto r = load_rig(std::span(bytes->data(), n));
        ASSERT_FALSE(r) << rig.source_name << ": a file cut to " << n << " of " << bytes->size() << " bytes loaded";
      }
    }
  auto bytes = encode_rig_file(test::chain_rig());
  auto r = load_rig(std::span(bytes->data(), bytes->size() - 1));
  EXPECT_NE(r.message().find("truncated"), std::string::npos) << r.message();
}

TEST(RigFileBadBytes, TrailingDataWrongVersionAndBadMagicAreRejectedWithAReason) {
  auto bytes = encode_rig_file(test::chain_rig());
  ASSERT_TRUE(bytes);
  std::vector<uint8_t> b = *bytes;
  b.push_back(0);
  auto r = load_rig(b);
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("trailing"), std::string::npos) << r.message();
  b = *bytes;
  b[4] = 10;  // version 10
  r = load_rig(b);
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("version 10"), std::string::npos) << r.message();
  b = *bytes;
  b[0] = 'X';
  r = load_rig(b);
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("magic"), std::string::npos) << r.message();
}

TEST(RigFileBadBytes, EveryCorruptedHeaderOrTableByteIsRejected) {
  auto bytes = encode_rig_file(test::chain_rig());
  ASSERT_TRUE(bytes);
  const size_t table_end = 24 + 16 * 7;
  for (size_t n = 0; n < table_end; ++n)
    for (uint8_t flip : {uint8_t(0x01), uint8_t(0x80), uint8_t(0xff)}) {
      std::vector<uint8_t> b = *bytes;
      b[n] ^= flip;
      auto r = load_rig(b);
      EXPECT_FALSE(r) << "byte " << n << " ^ " << int(flip) << " loaded";
    }
}

TEST(RigFileBadBytes, CorruptedPayloadFailsItsSectionChecksum) {
  auto bytes = encode_rig_file(test::chain_rig());
  ASSERT_TRUE(bytes);
  for (size_t n = 24 + 16 * 7; n < bytes->size(); ++n) {
    std::vector<uint8_t> b = *bytes;
    b[n] ^= 0x10;
    auto r = load_rig(b);
    ASSERT_FALSE(r) << "payload byte " << n;
    EXPECT_NE(r.message().find("checksum"), std::string::npos) << r.message();
  }
}

// A section cut short behind a valid checksum (the decoders see the truncation, not the CRC):
// every length of every section is rejected, and the reason names the section.
TEST(RigFileBadBytes, EveryTruncatedSectionBehindAValidChecksumIsRejectedWithItsName) {
  const char* tags[] = {"META", "VPOS", "TRIS", "SKIN", "SKEL", "TRAK", "SRCE"};
  for (int weight_bits : {8, 12})
    for (bool lossless : {false, true}) {
      RigQuantization q;
      q.weight_bits = weight_bits;
      q.lossless = lossless;
      auto bytes = encode_rig_file(test::seamed_rig(), q);
      ASSERT_TRUE(bytes);
      const auto sections = test::sections_of(*bytes);
      ASSERT_EQ(sections.size(), 7u);
      for (size_t s = 1; s < sections.size(); ++s)
        for (size_t n = 0; n < sections[s].size(); ++n) {
          auto cut = sections;
          cut[s].resize(n);
          auto r = load_rig(test::with_sections(*bytes, cut));
          ASSERT_FALSE(r) << tags[s] << " cut to " << n << " of " << sections[s].size() << " bytes loaded";
          EXPECT_NE(r.message().find(std::string("section ") + tags[s]), std::string::npos) << r.message();
        }
    }
}

// Any byte of any section changed behind a valid checksum: the loader gives a valid rig or an
// error that names a section (or, for a lossless file's floats, what makes the decoded rig
// invalid); it never crashes and never returns a rig that fails validation.
TEST(RigFileBadBytes, EveryCorruptedByteBehindAValidChecksumGivesAValidRigOrAReason) {
  for (bool lossless : {false, true}) {
    RigQuantization q;
    q.lossless = lossless;
    auto bytes = encode_rig_file(test::seamed_rig(), q);
    ASSERT_TRUE(bytes);
    size_t rejected = 0, tried = 0;
    for (size_t n = 24 + 16 * 7; n < bytes->size(); ++n)
      for (uint8_t flip : {uint8_t(0x01), uint8_t(0x80), uint8_t(0xff)}) {
        std::vector<uint8_t> b = *bytes;
        b[n] ^= flip;
        test::reseal(b);
        auto r = load_rig(b);
        ++tried;
        if (r) {
          EXPECT_TRUE(validate_rig(*r)) << "byte " << n << " ^ " << int(flip);
          continue;
        }
        ++rejected;
        EXPECT_TRUE(r.message().find("section ") != std::string::npos || r.message().find("decoded rig is invalid: ") == 0)
            << "byte " << n << ": " << r.message();
      }
    EXPECT_GT(rejected, tried / 4) << "the decoders check what they read";
  }
}

// Version 9's per-bone table (the last 2J bytes of META: J rotation bits, then J translation
// shifts): a bone finer than the file states, or coarser than a rotation can be, is refused with
// the bone named, and so is a table cut short.
TEST(RigFileBadBytes, APerBonePrecisionOutsideItsRangeIsRejected) {
  const Rig rig = test::chain_rig(12, 4, 6);
  const size_t J = rig.bone_count();
  auto bytes = encode_rig_file(rig);
  ASSERT_TRUE(bytes);
  const auto info = inspect_rig_file(*bytes);
  ASSERT_TRUE(info) << info.message();
  const auto sections = test::sections_of(*bytes);
  ASSERT_EQ(sections.size(), 7u);
  const size_t table = sections[0].size() - 2 * J;
  auto with_meta = [&](std::vector<uint8_t> meta) {
    auto changed = sections;
    changed[0] = std::move(meta);
    return load_rig(test::with_sections(*bytes, changed));
  };
  auto meta = sections[0];
  meta[table + 1] = uint8_t(info->rotation_bits + 1);
  auto r = with_meta(meta);
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("bone 1's rotation bits"), std::string::npos) << r.message();
  meta = sections[0];
  meta[table] = 3;
  EXPECT_FALSE(with_meta(meta));
  meta = sections[0];
  meta[table + J + 2] = 17;
  r = with_meta(meta);
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("bone 2's translation shift"), std::string::npos) << r.message();
  meta = sections[0];
  meta.pop_back();
  EXPECT_FALSE(with_meta(meta));
  EXPECT_TRUE(with_meta(sections[0])) << "the table as written loads";
}

// Version 6's own checks, each reached by a well-formed stream of wrong content (coding 5: the
// bytes as they are), with the reason each gives.
TEST(RigFileBadBytes, VersionSixStreamsOfWrongContentAreRejectedWithAReason) {
  const Rig rig = test::seamed_rig();
  const size_t V = rig.vertex_count();
  auto bytes = encode_rig_file(rig);
  ASSERT_TRUE(bytes);
  const auto sections = test::sections_of(*bytes);
  ASSERT_EQ(sections.size(), 7u);
  enum { kVpos = 1, kTris = 2, kSkin = 3, kSkel = 4 };
  auto expect_rejected = [&](size_t section, std::vector<uint8_t> replacement, const std::string& reason) {
    auto changed = sections;
    changed[section] = std::move(replacement);
    auto r = load_rig(test::with_sections(*bytes, changed));
    ASSERT_FALSE(r) << reason;
    EXPECT_NE(r.message().find(reason), std::string::npos) << r.message();
  };
  auto splice = [](const std::vector<uint8_t>& section, const test::StreamAt& at, const std::vector<uint8_t>& stream) {
    std::vector<uint8_t> out(section.begin(), section.begin() + std::ptrdiff_t(at.offset));
    out.insert(out.end(), stream.begin(), stream.end());
    out.insert(out.end(), section.begin() + std::ptrdiff_t(at.offset + 5 + at.size), section.end());
    return out;
  };
  // TRIS: mode 2, the index stream, then the renumbering's selectors and differences.
  const auto& tris = sections[kTris];
  ASSERT_EQ(tris[0], 2);
  const size_t index_end = 6 + test::get_u32(tris, 2);
  const auto renumbering = test::streams_at(tris, index_end, 2);
  ASSERT_EQ(renumbering.size(), 2u);
  expect_rejected(kTris, splice(tris, renumbering[0], test::stored_stream(std::vector<uint8_t>(V, 200))), "names no neighbour");
  expect_rejected(kTris, splice(tris, renumbering[1], test::stored_stream(std::vector<uint8_t>(4 * V, 0))),
                  "does not name every vertex exactly once");
  std::vector<uint8_t> bad_index = tris;
  bad_index[1] = 7;
  expect_rejected(kTris, bad_index, "unknown index coding 7");
  // VPOS: mode 4, the twins, then the residuals.
  const auto& vpos = sections[kVpos];
  ASSERT_EQ(vpos[0], 4);
  const auto twins = test::streams_at(vpos, 1, 2);
  ASSERT_EQ(twins.size(), 2u);
  std::vector<uint8_t> far_twin(4 * V, 0);
  far_twin[0] = 1;  // slot 0 has nothing before it
  expect_rejected(kVpos, splice(vpos, twins[0], test::stored_stream(far_twin)), "twin points before the first vertex");
  std::vector<uint8_t> bad_coding = vpos;
  bad_coding[twins[0].offset] = 9;
  expect_rejected(kVpos, bad_coding, "unknown stream coding 9");
  std::vector<uint8_t> short_stored = vpos;  // a stored stream must hold exactly its elements
  short_stored = splice(vpos, twins[0], test::stored_stream(std::vector<uint8_t>(4 * V - 4, 0)));
  expect_rejected(kVpos, short_stored, "expected");
  // SKIN: the width, then one copy flag per twin (three twins in the seamed rig, two copies).
  const auto& skin = sections[kSkin];
  const auto copies = test::streams_at(skin, 1, 1);
  ASSERT_EQ(copies.size(), 1u);
  ASSERT_EQ(copies[0].coding, 5) << "three flags are stored as they are";
  ASSERT_EQ(copies[0].size, 3u);
  std::vector<uint8_t> flags(skin.begin() + std::ptrdiff_t(copies[0].offset + 5), skin.begin() + std::ptrdiff_t(copies[0].offset + 8));
  EXPECT_EQ(flags, (std::vector<uint8_t>{1, 1, 0})) << "the seam's copies share their twins' skin, the third does not";
  expect_rejected(kSkin, splice(skin, copies[0], test::stored_stream(std::vector<uint8_t>{1, 2, 0})), "copy flag");
  // SKEL: the coding byte.
  std::vector<uint8_t> skel = sections[kSkel];
  skel[0] = 3;
  expect_rejected(kSkel, skel, "unknown coding 3");
}

// What version 6 adds keeps every vertex where the input had it: the renumbering gives back the
// input's vertex order, twins their exact shared position, and copies their twin's skin.
TEST(RigFile, SeamedRigKeepsItsVertexOrderTwinsAndSkins) {
  const Rig rig = test::seamed_rig();
  for (int weight_bits : {8, 12}) {
    RigQuantization q;
    q.weight_bits = weight_bits;
    auto bytes = encode_rig_file(rig, q);
    ASSERT_TRUE(bytes) << bytes.message();
    auto back = load_rig(*bytes);
    ASSERT_TRUE(back) << back.message();
    auto info = inspect_rig_file(*bytes);
    ASSERT_TRUE(info);
    ASSERT_EQ(back->vertex_count(), rig.vertex_count());
    for (size_t n = 0; n < rig.rest_positions.size(); ++n)
      EXPECT_LE(std::fabs(back->rest_positions[n] - rig.rest_positions[n]), 0.5f * info->position_step * 1.0001f) << n;
    // The triangles as the input has them, up to order and rotation.
    EXPECT_TRUE(same_triangles(back->triangles, rig.triangles));
    // Vertices at one input position load at one position, with one skin where the input's agree.
    const size_t V = rig.vertex_count();
    size_t pairs = 0;
    for (size_t a = 0; a < V; ++a)
      for (size_t b = a + 1; b < V; ++b) {
        if (!std::equal(&rig.rest_positions[3 * a], &rig.rest_positions[3 * a + 3], &rig.rest_positions[3 * b])) continue;
        ++pairs;
        EXPECT_TRUE(std::equal(&back->rest_positions[3 * a], &back->rest_positions[3 * a + 3], &back->rest_positions[3 * b]));
        const bool same_skin = std::equal(&rig.skin_bones[4 * a], &rig.skin_bones[4 * a + 4], &rig.skin_bones[4 * b]) &&
                               std::equal(&rig.skin_weights[4 * a], &rig.skin_weights[4 * a + 4], &rig.skin_weights[4 * b]);
        const bool back_same = std::equal(&back->skin_bones[4 * a], &back->skin_bones[4 * a + 4], &back->skin_bones[4 * b]) &&
                               std::equal(&back->skin_weights[4 * a], &back->skin_weights[4 * a + 4], &back->skin_weights[4 * b]);
        EXPECT_EQ(back_same, same_skin) << "vertices " << a << " and " << b;
      }
    EXPECT_EQ(pairs, 4u) << "the seam's two pairs, and the third copy with each of its two twins";
  }
}

TEST(RigFile, WriteIsAtomicAndErrorsNameTheFile) {
  test::ScratchDir dir;
  const Rig rig = test::chain_rig();
  ASSERT_TRUE(write_rig_file(dir / "a.oss", rig));
  auto back = read_rig_file(dir / "a.oss");
  ASSERT_TRUE(back) << back.message();
  EXPECT_EQ(back->bone_count(), rig.bone_count());
  EXPECT_EQ(dir.file_count(), 1u) << "no temporary file may be left behind";

  Rig bad = rig;
  bad.triangles.push_back(0);  // not a whole triangle
  Status st = write_rig_file(dir / "b.oss", bad);
  ASSERT_FALSE(st);
  EXPECT_NE(st.message().find("b.oss"), std::string::npos) << st.message();
  EXPECT_EQ(dir.file_count(), 1u);

  ASSERT_TRUE(write_file_atomic(dir / "c.oss", std::string_view("OSSR garbage")));
  auto r = read_rig_file(dir / "c.oss");
  ASSERT_FALSE(r);
  EXPECT_NE(r.message().find("c.oss"), std::string::npos) << r.message();
}

}  // namespace
}  // namespace ossify

namespace ossify {
namespace {

TEST(RigFile, ManyBonesUseSixteenBitIndices) {
  const Rig rig = test::chain_rig(30, 300, 3);
  auto bytes = encode_rig_file(rig);
  ASSERT_TRUE(bytes) << bytes.message();
  auto back = load_rig(*bytes);
  ASSERT_TRUE(back) << back.message();
  for (size_t i = 0; i < rig.vertex_count(); ++i)
    for (int s = 0; s < 4; ++s)
      if (rig.skin_weights[4 * i + size_t(s)] > 0.01f) {
        const uint16_t b = rig.skin_bones[4 * i + size_t(s)];
        bool found = false;
        for (int t = 0; t < 4; ++t) found |= back->skin_bones[4 * i + size_t(t)] == b && back->skin_weights[4 * i + size_t(t)] > 0;
        EXPECT_TRUE(found) << "vertex " << i << " lost bone " << b;
      }
}

}  // namespace
}  // namespace ossify

namespace ossify {
namespace {

// The animation `rig` approximates: its own frames plus a small, fixed wobble of `amplitude`
// (vertex coordinate n of frame k moves by amplitude · sin(a·n + b·k)).
MeshAnimation wobbled(const Rig& rig, float amplitude, unsigned a, unsigned b) {
  MeshAnimation out;
  out.rest = rig.rest_positions;
  out.triangles = rig.triangles;
  std::vector<float> frame(rig.rest_positions.size());
  for (size_t k = 0; k < rig.frame_count(); ++k) {
    reconstruct_frame(rig, k, frame);
    for (size_t n = 0; n < frame.size(); ++n) frame[n] += amplitude * std::sin(float(a * n + b * k));
    out.frames.insert(out.frames.end(), frame.begin(), frame.end());
  }
  return out;
}

TEST(RigFile, ErrorBudgetTightensQuantizationUntilItHolds) {
  const Rig rig = test::chain_rig(40, 5, 8);
  const MeshAnimation a = wobbled(rig, 2e-4f, 7, 1);
  RigQuantization coarse;
  coarse.position_tolerance = coarse.translation_tolerance = 2e-3;
  coarse.rotation_bits = 8;
  coarse.weight_bits = 4;
  auto r = encode_rig_file_within_budget(rig, a, 0.02, coarse);
  ASSERT_TRUE(r) << r.message();
  EXPECT_GT(r->tightenings, 0) << "the coarse start should not meet a 2% budget";
  EXPECT_LE(r->stored.erms, 1.02 * r->float_erms);
  EXPECT_LT(r->quantization.position_tolerance, coarse.position_tolerance);
  // The bytes are the file for the settings reported.
  auto again = encode_rig_file(rig, r->quantization);
  ASSERT_TRUE(again);
  EXPECT_EQ(*again, r->bytes);

  // The ladder: the first level within the budget, and every coarser level was over it.
  auto ladder = encode_rig_file_smallest_within_budget(rig, a, 0.02);
  ASSERT_TRUE(ladder) << ladder.message();
  EXPECT_LE(ladder->stored.erms, 1.02 * ladder->float_erms);
  for (int level = 0; level < ladder->level; ++level) {
    auto coarser = load_rig(*encode_rig_file(rig, quantization_level(level)));
    ASSERT_TRUE(coarser);
    EXPECT_GT(rig_error(*coarser, a)->erms, 1.02 * ladder->float_erms) << "level " << level << " was within budget";
  }
  // The single-quantity search after the ladder only ever keeps a smaller file, and the bytes are
  // the file for the settings reported.
  EXPECT_LE(ladder->bytes.size(), encode_rig_file(rig, quantization_level(ladder->level))->size());
  EXPECT_EQ(*encode_rig_file(rig, ladder->quantization), ladder->bytes);
  // The search's stored rigs are measured on several threads: the same file at any count.
  for (int threads : {1, 2, 3}) {
    auto t = encode_rig_file_smallest_within_budget(rig, a, 0.02, false, threads);
    ASSERT_TRUE(t) << t.message();
    EXPECT_EQ(t->bytes, ladder->bytes) << threads << " threads";
    EXPECT_EQ(t->stored.erms, ladder->stored.erms) << threads << " threads";
  }
  // Each level is finer than the one before.
  for (int level = 1; level < kQuantizationLevels; ++level) {
    const RigQuantization c = quantization_level(level - 1), f = quantization_level(level);
    EXPECT_LE(f.position_tolerance, c.position_tolerance);
    EXPECT_GE(f.rotation_bits, c.rotation_bits);
    EXPECT_GE(f.weight_bits, c.weight_bits);
  }
}

// rig_error_within is rig_error, bit for bit at any thread count, where the erms is within its
// limit, and nothing exactly where it is above: the search's trials keep the files full
// measurements would.
TEST(RigError, WithinALimitIsTheFullMeasureOrNothing) {
  const Rig rig = test::chain_rig(40, 5, 8);
  const MeshAnimation a = wobbled(rig, 1e-3f, 3, 5);
  auto full = rig_error(rig, a);
  ASSERT_TRUE(full) << full.message();
  ASSERT_GT(full->erms, 0.0);
  for (int threads : {1, 2, 3, 0}) {
    auto all = rig_error_within(rig, a, -1, threads);
    ASSERT_TRUE(all && *all);
    EXPECT_EQ((*all)->erms, full->erms) << threads << " threads";
    EXPECT_EQ((*all)->rms, full->rms);
    EXPECT_EQ((*all)->kg, full->kg);
    EXPECT_EQ((*all)->max_err, full->max_err);
    auto at = rig_error_within(rig, a, full->erms, threads);
    ASSERT_TRUE(at && *at) << "a limit equal to the erms is met";
    EXPECT_EQ((*at)->erms, full->erms);
    auto below = rig_error_within(rig, a, std::nextafter(full->erms, 0.0), threads);
    ASSERT_TRUE(below);
    EXPECT_FALSE(*below) << threads << " threads";
    auto far_below = rig_error_within(rig, a, 0.01 * full->erms, threads);
    ASSERT_TRUE(far_below);
    EXPECT_FALSE(*far_below);
  }
  MeshAnimation shorter = a;
  shorter.frames.resize(shorter.frames.size() - rig.rest_positions.size());
  EXPECT_FALSE(rig_error_within(rig, shorter, 1.0, 2));
  // Per clip too: two clips, each measured on its own frames at any thread count.
  Rig two = rig;
  two.clips = {Clip{"a", rig.fps, 0, 3}, Clip{"b", rig.fps, 3, rig.frame_count() - 3}};
  auto one_thread = clip_errors(two, a, 0, 1);
  ASSERT_TRUE(one_thread && one_thread->size() == 2u) << (one_thread ? "" : one_thread.message());
  for (int threads : {2, 3, 0}) {
    auto per_clip = clip_errors(two, a, 0, threads);
    ASSERT_TRUE(per_clip && per_clip->size() == 2u);
    for (size_t c = 0; c < 2; ++c) {
      EXPECT_EQ((*per_clip)[c].erms, (*one_thread)[c].erms) << threads << " threads, clip " << c;
      EXPECT_EQ((*per_clip)[c].max_err, (*one_thread)[c].max_err);
    }
  }
}

// The bound the search stops on: never above the erms over all the frames, and equal to it once
// every frame is in.
TEST(Metrics, TheLowerBoundNeverExceedsTheErmsOverEveryFrame) {
  std::vector<float> rest = {0, 0, 0, 2, 0, 0, 0, 2, 0};
  ErrorAccumulator acc(3, bounding_box_diagonal(rest));
  std::vector<float> recon = rest;
  const size_t F = 5;
  double bound = 0;
  for (size_t k = 0; k < F; ++k) {
    recon[0] = 0.1f * float(k);
    acc.add_frame(rest, recon);
    const double b = acc.erms_lower_bound(F);
    EXPECT_GE(b, bound);
    bound = b;
  }
  EXPECT_EQ(acc.erms_lower_bound(F), acc.result().erms);
  EXPECT_GT(acc.erms_lower_bound(F - 1), acc.result().erms) << "fewer frames, the same error: a larger mean";
}

}  // namespace
}  // namespace ossify
