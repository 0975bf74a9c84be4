#include "ossify/runtime/skin_partition.h"

#include <algorithm>

namespace ossify::runtime {

namespace {

constexpr size_t kChunk = 16;       // vertices added to a run at a time: the table loop's block
constexpr size_t kRunBones = 32;    // a run's table: one two-register float permute

}  // namespace

SkinPartition partition_skin(std::span<const uint16_t> bones, std::span<const uint16_t> weights, size_t bone_count) {
  SkinPartition p;
  if (bone_count == 0 || bones.size() % 4 != 0 || weights.size() != bones.size()) return p;
  const size_t V = bones.size() / 4;
  p.vertex_count = V;
  p.palette_size = bone_count;
  p.local_bones.assign(4 * V, 0);
  auto bone_of = [&](size_t n) { return std::min<size_t>(bones[n], bone_count - 1); };
  // The current run's bones, as a set over the palette.
  std::vector<bool> in_run(bone_count, false);
  SkinRun run;
  auto close_run = [&] {
    if (run.vertex_count == 0) return;
    for (uint32_t l = 0; l < run.bone_count; ++l) in_run[run.bones[l]] = false;
    p.runs.push_back(run);
    run = SkinRun{};
  };
  for (size_t c = 0; c < V; c += kChunk) {
    const size_t end = std::min(V, c + kChunk);
    // The chunk's bones that the current run lacks, in first-use order.
    uint16_t fresh[4 * kChunk];
    size_t fresh_count = 0;
    auto collect_fresh = [&] {
      fresh_count = 0;
      for (size_t n = 4 * c; n < 4 * end; ++n) {
        if (weights[n] == 0) continue;
        const uint16_t j = uint16_t(bone_of(n));
        if (!in_run[j] && std::find(fresh, fresh + fresh_count, j) == fresh + fresh_count) fresh[fresh_count++] = j;
      }
    };
    collect_fresh();
    if (run.bone_count + fresh_count > kRunBones || run.vertex_count + (end - c) > kMaxSkinRunVertices) {
      close_run();
      collect_fresh();  // against the empty run: every bone of the chunk
    }
    if (fresh_count > kRunBones) {
      // Too many bones for one table even alone: a run of its own, on the global indices.
      close_run();
      run.first_vertex = uint32_t(c), run.vertex_count = uint32_t(end - c), run.bone_count = 0;
      for (size_t n = 4 * c; n < 4 * end; ++n) p.local_bones[n] = bones[n];
      p.runs.push_back(run);
      run = SkinRun{};
      continue;
    }
    if (run.vertex_count == 0) run.first_vertex = uint32_t(c);
    for (size_t f = 0; f < fresh_count; ++f) {
      run.bones[run.bone_count++] = fresh[f];
      in_run[fresh[f]] = true;
    }
    run.vertex_count += uint32_t(end - c);
    for (size_t i = c; i < end; ++i) {
      // A zero weight reads the vertex's first weighted bone: any local index is harmless there.
      uint16_t fallback = 0;
      for (size_t s = 0; s < 4; ++s)
        if (weights[4 * i + s] != 0) {
          fallback = uint16_t(std::find(run.bones, run.bones + run.bone_count, bone_of(4 * i + s)) - run.bones);
          break;
        }
      for (size_t s = 0; s < 4; ++s) {
        const size_t n = 4 * i + s;
        p.local_bones[n] = weights[n] == 0 ? fallback
                                           : uint16_t(std::find(run.bones, run.bones + run.bone_count, bone_of(n)) - run.bones);
      }
    }
  }
  close_run();
  return p;
}

double mean_run_vertices(const SkinPartition& partition) {
  return partition.runs.empty() ? 0.0 : double(partition.vertex_count) / double(partition.runs.size());
}

}  // namespace ossify::runtime
