// Rig-file speed: load_rig (validate, checksum, decode, rebuild the global tracks) and the writer,
// in bytes of file per second. OSSIFY_BENCH_RIG names an .oss file to measure (bench/rig_file_table.sh
// writes horse-gallop at 30 bones); without it the benchmarks use a synthetic rig of similar size.
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdlib>

#include "../tests/rig_fixture.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/rig_file.h"
#include "ossify/formats/rig_reconstruction.h"

namespace {

std::vector<uint8_t> bench_file() {
  if (const char* path = std::getenv("OSSIFY_BENCH_RIG")) {
    auto text = ossify::read_file(path);
    if (text) return std::vector<uint8_t>(text->begin(), text->end());
  }
  return *ossify::encode_rig_file(ossify::test::chain_rig(4000, 30, 48));
}

void BM_LoadRig(benchmark::State& state) {
  const std::vector<uint8_t> bytes = bench_file();
  for (auto _ : state) {
    auto rig = ossify::load_rig(bytes);
    if (!rig) state.SkipWithError(rig.message().c_str());
    benchmark::DoNotOptimize(rig);
  }
  state.SetBytesProcessed(int64_t(state.iterations()) * int64_t(bytes.size()));
  state.counters["file_bytes"] = double(bytes.size());
}
BENCHMARK(BM_LoadRig)->Unit(benchmark::kMicrosecond);

// The streaming case: one caller-owned Rig reused across loads.
void BM_LoadRigInto(benchmark::State& state) {
  const std::vector<uint8_t> bytes = bench_file();
  ossify::Rig rig;
  for (auto _ : state) {
    if (ossify::Status st = ossify::load_rig_into(bytes, rig); !st) state.SkipWithError(st.message().c_str());
    benchmark::DoNotOptimize(rig.rotations.data());
  }
  state.SetBytesProcessed(int64_t(state.iterations()) * int64_t(bytes.size()));
}
BENCHMARK(BM_LoadRigInto)->Unit(benchmark::kMicrosecond);

void BM_InspectRig(benchmark::State& state) {
  const std::vector<uint8_t> bytes = bench_file();
  for (auto _ : state) benchmark::DoNotOptimize(ossify::inspect_rig_file(bytes));
  state.SetBytesProcessed(int64_t(state.iterations()) * int64_t(bytes.size()));
}
BENCHMARK(BM_InspectRig)->Unit(benchmark::kMicrosecond);

void BM_EncodeRig(benchmark::State& state) {
  const std::vector<uint8_t> bytes = bench_file();
  const ossify::Rig rig = *ossify::load_rig(bytes);
  for (auto _ : state) benchmark::DoNotOptimize(ossify::encode_rig_file(rig));
  state.SetBytesProcessed(int64_t(state.iterations()) * int64_t(bytes.size()));
}
BENCHMARK(BM_EncodeRig)->Unit(benchmark::kMillisecond);

// The writer's search for the smallest file within 2% of the float rig's erms (what `encode -o`
// runs), on the threads given: each trial is encoded, loaded back and measured against every
// frame. The animation is the rig's own motion with a small fixed wobble, so the search walks
// several levels; the file is the same at any thread count.
void BM_SmallestWithinBudget(benchmark::State& state) {
  const ossify::Rig rig = ossify::test::chain_rig(4000, 30, 96);
  ossify::MeshAnimation a;
  a.rest = rig.rest_positions;
  a.triangles = rig.triangles;
  std::vector<float> frame(rig.rest_positions.size());
  for (size_t k = 0; k < rig.frame_count(); ++k) {
    ossify::reconstruct_frame(rig, k, frame);
    for (size_t n = 0; n < frame.size(); ++n) frame[n] += 2e-4f * std::sin(float(n * 7 + k));
    a.frames.insert(a.frames.end(), frame.begin(), frame.end());
  }
  size_t bytes = 0;
  for (auto _ : state) {
    auto file = ossify::encode_rig_file_smallest_within_budget(rig, a, 0.02, false, int(state.range(0)));
    if (!file) state.SkipWithError(file.message().c_str());
    else bytes = file->bytes.size();
  }
  state.counters["file_bytes"] = double(bytes);
  state.counters["vertex_frames"] = double(a.vertex_count() * a.frame_count());
}
BENCHMARK(BM_SmallestWithinBudget)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
