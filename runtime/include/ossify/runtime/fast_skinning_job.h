// The CPU fast path for linear-blend skinning. Same maths as SkinningJob, with the layout a
// streaming pass wants: 12-byte positions in, 8-byte bone indices, 8-byte unorm16 weights, 12-byte
// positions out (40 bytes per vertex, the roofline in docs/DESIGN.md §8). With AVX-512 and at
// most 64 bones, 16 or 32 vertices at a time look every matrix entry up in registers; with more
// bones and a SkinPartition, each run of vertices does so from a table of its own 32 bones;
// otherwise each vertex blends its four bones' matrices with the widest vector unit the CPU has
// (AVX-512, else AVX2/FMA, checked once at run time), else with the scalar loop. A plain struct of
// caller-owned spans; Run() allocates nothing.
// Index letters: i vertex, j bone.
#pragma once

#include <algorithm>
#include <cstdint>
#include <span>

#include "ossify/formats/skin_unorm16.h"
#include "ossify/runtime/skin_partition.h"
#include "ossify/runtime/skinning_job.h"
#include "ossify/runtime/worker_pool.h"

namespace ossify::runtime {

// Floats of scratch a FastSkinningJob needs for a palette of `bone_count` bones: the palette
// repacked for the inner loop (per matrix entry, a table across the bones for up to 64 bones;
// else 32 floats per bone), with room to align it to 64 bytes.
constexpr size_t fast_skinning_scratch_floats(size_t bone_count) { return std::max<size_t>(32 * bone_count, 12 * 64 + 16); }

// Which inner loop a FastSkinningJob runs. kBest picks the widest the CPU supports; the others
// force one (tests compare each with the reference).
enum class SkinningIsa : uint8_t { kBest, kAvx512, kAvx2Fma, kScalar };

struct FastSkinningJob {
  std::span<const Matrix3x4> palette;     // J, non-empty
  std::span<const float> rest_positions;  // V x 3
  std::span<const uint16_t> bones;        // V x 4; an index >= J reads bone J − 1 (never out of bounds)
  std::span<const uint16_t> weights;      // V x 4, unorm16 (65535 = 1), summing to 65535 per vertex
  std::span<float> out_positions;         // V x 3, written
  std::span<float> scratch;               // >= fast_skinning_scratch_floats(J) floats
  WorkerPool* pool = nullptr;             // optional: split the vertices over its threads
  SkinningIsa isa = SkinningIsa::kBest;
  // Optional, from partition_skin(bones, weights, J): with AVX-512 and more than 32 bones, each
  // run of vertices is skinned with the 32-entry table loop on its own bones. Ignored where its
  // runs average under 64 vertices (mean_run_vertices), below 33 bones, and on other loops. It
  // must come from these `bones` and `weights`: Validate() checks its sizes only, and a stale one
  // (other indices, same sizes) skins wrongly, though it never reads outside the palette.
  const SkinPartition* partition = nullptr;

  // True when the palette is non-empty, every span has the size its comment states, this CPU
  // supports `isa`, and a partition, if any, was built for these V vertices and J bones.
  bool Validate() const;

  // Skins every vertex; returns Validate(). The result matches SkinningJob on the same weights
  // (divided by 65535) to float rounding.
  bool Run() const;

  // Which inner loop Run() uses on this CPU by default: "avx512", "avx2+fma" or "scalar".
  static const char* Isa();
  // Whether this CPU can run `isa` (kBest and kScalar always).
  static bool Supports(SkinningIsa isa);
  // kBest resolved to the loop it stands for on this CPU; any other value unchanged.
  static SkinningIsa Resolve(SkinningIsa isa);
  // The name of Resolve(isa), as Isa() spells it.
  static const char* IsaName(SkinningIsa isa);
  // Which loop Run() takes for `isa` and a palette of `bone_count` bones, in words: on AVX-512,
  // up to 64 bones look each matrix entry up for 16 or 32 vertices at once; beyond, each vertex
  // loads its bones' matrices. With `partitioned` (a partition Run() uses), the runs' tables.
  static const char* KernelName(SkinningIsa isa, size_t bone_count, bool partitioned = false);
  // Whether Run() would use `partition` for this job's palette and ISA.
  bool UsesPartition() const;
};

// The unorm16 weights this job reads (shared with the GPU path and the glTF export).
using ossify::weights_to_unorm16;

}  // namespace ossify::runtime
