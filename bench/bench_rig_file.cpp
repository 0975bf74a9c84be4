// Rig-file speed: load_rig (validate, checksum, decode, rebuild the global tracks) and the writer,
// in bytes of file per second. OSSIFY_BENCH_RIG names an .oss file to measure (bench/rig_file_table.sh
// writes horse-gallop at 30 bones); without it the benchmarks use a synthetic rig of similar size.
#include <benchmark/benchmark.h>

#include <cstdlib>

#include "../tests/rig_fixture.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/rig_file.h"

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

}  // namespace

BENCHMARK_MAIN();
