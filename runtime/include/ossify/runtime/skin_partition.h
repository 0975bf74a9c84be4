// Runs of vertices whose influences use at most 32 distinct bones, each run with its bones and
// every vertex's indices rewritten into that list: the bone partition that real-time engines build
// for GPU palettes, here for the CPU fast path. With one, FastSkinningJob skins a palette of any
// size with its fastest loop (entries looked up in registers from a 32-entry table per run)
// instead of loading every influence's matrix per vertex. Meshes ordered for the vertex cache are
// coherent: horse-gallop encoded at 128 bones uses 9 distinct bones per 64 vertices on average,
// and never more than 32. Built once per mesh; it depends only on the bone indices and weights.
// Index letters: i vertex, j bone, l a bone's place in its run's list.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

namespace ossify::runtime {

// Vertices [first_vertex, first_vertex + vertex_count). With bone_count > 0 their indices into
// SkinPartition::local_bones point into bones[0 .. bone_count). bone_count == 0 marks a run of 16
// vertices that alone use more than 32 bones: it is skinned from the global indices.
struct SkinRun {
  uint32_t first_vertex = 0, vertex_count = 0;
  uint32_t bone_count = 0;
  uint16_t bones[32] = {};  // j of each l
};

struct SkinPartition {
  size_t vertex_count = 0;  // V the partition was built for
  size_t palette_size = 0;  // J: indices >= J were read as J − 1, as the job does
  std::vector<SkinRun> runs;           // in vertex order, covering [0, V)
  std::vector<uint16_t> local_bones;   // V x 4: l of each influence (a zero weight's l is any valid one)
};

// Most vertices in one run: a run's table is rebuilt every frame, and 1024 vertices make that a
// small share of the run's work while keeping runs short enough to split across threads.
inline constexpr uint32_t kMaxSkinRunVertices = 1024;

// Partitions a skin of V = bones.size() / 4 vertices (4 influences each, unorm16 weights as
// FastSkinningJob reads them) over a palette of `bone_count` (>= 1) bones: runs grow 16 vertices
// at a time while their distinct bones (those with non-zero weight) stay at most 32, up to
// kMaxSkinRunVertices. Allocates; returns an empty partition (no runs) when the spans' sizes
// disagree or bone_count is 0.
SkinPartition partition_skin(std::span<const uint16_t> bones, std::span<const uint16_t> weights, size_t bone_count);

// Mean vertices per run: below about 64 the runs' tables cost more than they save, and
// FastSkinningJob ignores the partition (an incoherent skin, such as random bones per vertex).
double mean_run_vertices(const SkinPartition& partition);

}  // namespace ossify::runtime
