// Runtime speed: skinned vertices per second for the CPU reference, the CPU fast path on 1 and 2
// threads, and GL compute (llvmpipe here, the real GPU elsewhere), beside a STREAM-like copy of
// the same 40 bytes per vertex (the memory roofline), with and without skin partitions, and on a
// real rig's skin (OSSIFY_BENCH_SKIN_RIG names its .oss file); the palette for 30 bones; and
// loading horse-gallop and skinning its first frame (OSSIFY_BENCH_RIG names the .oss file).
#include <benchmark/benchmark.h>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <map>
#include <memory>
#include <tuple>

#if defined(__x86_64__)
#include <immintrin.h>
#endif

#include "../tests/rig_fixture.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/rig_file.h"
#include "ossify/runtime/fast_skinning_job.h"
#include "ossify/runtime/gpu_context.h"
#include "ossify/runtime/gpu_skinner.h"
#include "ossify/runtime/animation_jobs.h"
#include "ossify/runtime/player.h"

namespace {

using namespace ossify;

struct Workload {
  std::vector<runtime::Matrix3x4> palette;
  std::vector<float> rest, weights, out;
  std::vector<uint16_t> bones, unorm;
};

// V vertices with 4 influences each on J bones, deterministic. Each vertex's four bones are
// neighbours (base .. base + 3). The base is random per vertex unless `coherent`: then it follows
// the vertex order (vertex i near bone i / 40), as in a mesh ordered for the vertex cache, where a
// run of 64 vertices uses a few bones (horse-gallop encoded at 128 bones: 9 on average, 32 at most).
const Workload& workload(size_t V, size_t J = 64, bool coherent = false) {
  static std::map<std::tuple<size_t, size_t, bool>, std::unique_ptr<Workload>> cache;
  auto& w = cache[{V, J, coherent}];
  if (w) return *w;
  w = std::make_unique<Workload>();
  uint32_t s = 12345;
  auto next = [&] { return (s = s * 1664525u + 1013904223u) >> 8; };
  auto u = [&] { return float(next()) / float(1u << 24); };
  for (size_t j = 0; j < J; ++j) {
    float q[4] = {u() - 0.5f, u() - 0.5f, u() - 0.5f, u() - 0.5f}, n = 0;
    for (float v : q) n += v * v;
    for (float& v : q) v /= std::sqrt(n);
    const float t[3] = {u(), u(), u()};
    w->palette.push_back(runtime::palette_matrix(q, t));
  }
  w->rest.resize(3 * V), w->out.resize(3 * V), w->weights.resize(4 * V), w->bones.resize(4 * V), w->unorm.resize(4 * V);
  for (size_t i = 0; i < V; ++i) {
    for (int c = 0; c < 3; ++c) w->rest[3 * i + size_t(c)] = u();
    const uint16_t base = uint16_t(coherent ? (i / 40 + next() % 2) % (J - 3) : next() % (J - 3));
    float sum = 0;
    for (int k = 0; k < 4; ++k) w->bones[4 * i + size_t(k)] = uint16_t(base + k), w->weights[4 * i + size_t(k)] = u() + 0.05f, sum += w->weights[4 * i + size_t(k)];
    for (int k = 0; k < 4; ++k) w->weights[4 * i + size_t(k)] /= sum;
  }
  runtime::weights_to_unorm16(w->weights, w->unorm);
  return *w;
}

void set_vertices(benchmark::State& state, size_t V) {
  state.SetItemsProcessed(int64_t(state.iterations()) * int64_t(V));
  state.SetBytesProcessed(int64_t(state.iterations()) * int64_t(V) * 40);
}

void BM_SkinReference(benchmark::State& state) {
  const size_t V = size_t(state.range(0));
  const Workload& w = workload(V);
  std::vector<float> out(3 * V);
  runtime::SkinningJob job{w.palette, w.rest, w.bones, w.weights, out};
  for (auto _ : state) {
    job.Run();
    benchmark::DoNotOptimize(out.data());
  }
  set_vertices(state, V);
}
BENCHMARK(BM_SkinReference)->Arg(10000)->Arg(100000)->Arg(1000000)->Unit(benchmark::kMicrosecond);

// range(1): threads; range(2): the inner loop, 0 the best this CPU has (what users get), 1
// AVX2/FMA forced; range(3): bones. On AVX-512 the loop depends on the bone count: up to 32 and
// up to 64 bones look matrix entries up in registers, beyond that each vertex loads matrices.
void BM_SkinFast(benchmark::State& state) {
  const size_t V = size_t(state.range(0));
  const Workload& w = workload(V, size_t(state.range(3)));
  std::vector<float> out(3 * V), scratch(runtime::fast_skinning_scratch_floats(w.palette.size()));
  runtime::WorkerPool pool(int(state.range(1)));
  runtime::FastSkinningJob job{w.palette, w.rest, w.bones, w.unorm, out, scratch, &pool};
  job.isa = state.range(2) == 0 ? runtime::SkinningIsa::kBest : runtime::SkinningIsa::kAvx2Fma;
  if (!job.Validate()) {
    state.SkipWithError("this CPU lacks the inner loop");
    return;
  }
  for (auto _ : state) {
    job.Run();
    benchmark::DoNotOptimize(out.data());
  }
  set_vertices(state, V);
  state.SetLabel(runtime::FastSkinningJob::KernelName(job.isa, w.palette.size()));
}
// 30 bones is horse-gallop's rig; 64 and 128 are larger game characters.
BENCHMARK(BM_SkinFast)
    ->ArgNames({"V", "threads", "avx2", "bones"})
    ->ArgsProduct({{10000, 100000, 1000000}, {1, 2}, {0}, {30, 64, 128}})
    ->ArgsProduct({{10000, 100000, 1000000}, {1, 2}, {1}, {64}})
    ->Unit(benchmark::kMicrosecond)
    ->UseRealTime();

// The roofline: read 28 bytes and write 12 per vertex, as the skinning does, with nothing else.
void BM_StreamCopy(benchmark::State& state) {
  const size_t V = size_t(state.range(0));
  const Workload& w = workload(V);
  std::vector<float> out(3 * V);
  runtime::WorkerPool pool(int(state.range(1)));
  for (auto _ : state) {
    pool.run(V, [&](size_t b, size_t e) {
      for (size_t i = b; i < e; ++i) {
        // Touch every input byte: positions, bones and weights; write the positions.
        const float f = float(w.bones[4 * i] ^ w.unorm[4 * i + 3]) * 1e-30f;
        out[3 * i] = w.rest[3 * i] + f;
        out[3 * i + 1] = w.rest[3 * i + 1];
        out[3 * i + 2] = w.rest[3 * i + 2] + float(w.unorm[4 * i + 1] ^ w.bones[4 * i + 2]) * 1e-30f;
      }
    });
    benchmark::DoNotOptimize(out.data());
  }
  set_vertices(state, V);
}
BENCHMARK(BM_StreamCopy)->ArgsProduct({{10000, 100000, 1000000}, {1, 2}})->Unit(benchmark::kMicrosecond)->UseRealTime();

#if defined(__x86_64__)
// The same bytes with non-temporal stores (docs/DESIGN.md §8's roofline): the written positions
// skip the cache, so there is no read-for-ownership and the inputs stay cached. Reads every
// bone and weight byte, copies the positions 8 vertices (96 bytes) at a time.
__attribute__((target("avx2"))) void stream_copy_non_temporal(const Workload& w, float* out, size_t b, size_t e) {
  __m256i seen = _mm256_setzero_si256();
  size_t i = b;
  // A prologue to the first 32-byte-aligned output group of 8 vertices.
  for (; i < e && (reinterpret_cast<uintptr_t>(out + 3 * i) % 32 != 0); ++i)
    for (int c = 0; c < 3; ++c) out[3 * i + size_t(c)] = w.rest[3 * i + size_t(c)];
  for (; i + 8 <= e; i += 8) {
    const __m256i* bones = reinterpret_cast<const __m256i*>(w.bones.data() + 4 * i);
    const __m256i* weights = reinterpret_cast<const __m256i*>(w.unorm.data() + 4 * i);
    seen = _mm256_xor_si256(seen, _mm256_xor_si256(_mm256_xor_si256(_mm256_loadu_si256(bones), _mm256_loadu_si256(bones + 1)),
                                                   _mm256_xor_si256(_mm256_loadu_si256(weights), _mm256_loadu_si256(weights + 1))));
    for (int c = 0; c < 3; ++c) _mm256_stream_ps(out + 3 * i + 8 * size_t(c), _mm256_loadu_ps(w.rest.data() + 3 * i + 8 * size_t(c)));
  }
  for (; i < e; ++i)
    for (int c = 0; c < 3; ++c) out[3 * i + size_t(c)] = w.rest[3 * i + size_t(c)];
  _mm_sfence();
  benchmark::DoNotOptimize(seen);
}

void BM_StreamCopyNonTemporal(benchmark::State& state) {
  if (!__builtin_cpu_supports("avx2")) {
    state.SkipWithError("no AVX2");
    return;
  }
  const size_t V = size_t(state.range(0));
  const Workload& w = workload(V);
  std::vector<float> out(3 * V);
  runtime::WorkerPool pool(int(state.range(1)));
  for (auto _ : state) {
    pool.run(V, [&](size_t b, size_t e) { stream_copy_non_temporal(w, out.data(), b, e); });
    benchmark::DoNotOptimize(out.data());
  }
  set_vertices(state, V);
}
BENCHMARK(BM_StreamCopyNonTemporal)->ArgsProduct({{10000, 100000, 1000000}, {1, 2}})->Unit(benchmark::kMicrosecond)->UseRealTime();

// The fast path against the roofline, measured alternately in one loop: each iteration skins
// once and runs the non-temporal copy once, so both see the same machine. On this VM separate
// benchmarks drift by up to 2x between runs, which makes a ratio of two of them meaningless.
// Reports the fast path's time, and as counters both rates and `of_roofline` (skin rate / copy
// rate). With `partitioned`, the job gets partition_skin's runs.
void skin_against_roofline(benchmark::State& state, const Workload& w, int threads, bool partitioned) {
  if (!__builtin_cpu_supports("avx2")) {
    state.SkipWithError("no AVX2");
    return;
  }
  const size_t V = w.rest.size() / 3;
  std::vector<float> out(3 * V), copy(3 * V), scratch(runtime::fast_skinning_scratch_floats(w.palette.size()));
  runtime::WorkerPool pool(threads);
  runtime::FastSkinningJob job{w.palette, w.rest, w.bones, w.unorm, out, scratch, &pool};
  const runtime::SkinPartition partition = runtime::partition_skin(w.bones, w.unorm, w.palette.size());
  if (partitioned) job.partition = &partition;
  double skin_s = 0, copy_s = 0;
  using Clock = std::chrono::steady_clock;
  for (auto _ : state) {
    const auto t0 = Clock::now();
    job.Run();
    const auto t1 = Clock::now();
    pool.run(V, [&](size_t b, size_t e) { stream_copy_non_temporal(w, copy.data(), b, e); });
    const auto t2 = Clock::now();
    skin_s += std::chrono::duration<double>(t1 - t0).count();
    copy_s += std::chrono::duration<double>(t2 - t1).count();
    state.SetIterationTime(std::chrono::duration<double>(t1 - t0).count());
    benchmark::DoNotOptimize(out.data());
    benchmark::DoNotOptimize(copy.data());
  }
  const double n = double(state.iterations()) * double(V);
  state.counters["skin_Mps"] = n / skin_s / 1e6;
  state.counters["roofline_Mps"] = n / copy_s / 1e6;
  state.counters["of_roofline"] = copy_s / skin_s;
  if (partitioned) state.counters["run_vertices"] = runtime::mean_run_vertices(partition);
  state.SetLabel(runtime::FastSkinningJob::KernelName(job.isa, w.palette.size(), job.UsesPartition()));
}

// range(0): vertices, range(1): threads, range(2): bones, range(3): the layout (below).
void BM_SkinFastAgainstRoofline(benchmark::State& state) {
  const bool coherent = state.range(3) != 0, partitioned = state.range(3) == 1;
  skin_against_roofline(state, workload(size_t(state.range(0)), size_t(state.range(2)), coherent), int(state.range(1)),
                        partitioned);
}
// range(3): 0 random bones per vertex; 1 coherent bones, skinned with a partition
// (partition_skin); 2 the same coherent bones without one.
BENCHMARK(BM_SkinFastAgainstRoofline)
    ->ArgNames({"V", "threads", "bones", "coherent"})
    ->ArgsProduct({{1000000}, {1, 2}, {30, 64, 128}, {0}})
    ->ArgsProduct({{1000000}, {1, 2}, {64, 128, 256}, {1, 2}})
    ->Unit(benchmark::kMicrosecond)
    ->UseManualTime();

// A real skin at 1M vertices: the skin and rest positions of the rig in OSSIFY_BENCH_SKIN_RIG (an
// .oss file; for example horse-gallop encoded at 128 bones) repeated until a million vertices,
// posed at its first frame. range(0): threads, range(1): 1 with partition_skin's runs, 0 without.
void BM_SkinRigAgainstRoofline(benchmark::State& state) {
  const char* path = std::getenv("OSSIFY_BENCH_SKIN_RIG");
  if (!path) {
    state.SkipWithError("set OSSIFY_BENCH_SKIN_RIG to an .oss file (ossify encode INPUT --bones 128 -o X.oss)");
    return;
  }
  static std::unique_ptr<Workload> w;
  if (!w) {
    auto rig = read_rig_file(path);
    if (!rig) {
      state.SkipWithError(rig.message().c_str());
      return;
    }
    w = std::make_unique<Workload>();
    w->palette.resize(rig->bone_count());
    runtime::Player(*rig).sample(0, runtime::PlaybackMode::kClamp, w->palette);
    const size_t V = rig->vertex_count(), copies = (1000000 + V - 1) / V;
    std::vector<uint16_t> unorm(4 * V);
    runtime::weights_to_unorm16(rig->skin_weights, unorm);
    for (size_t c = 0; c < copies; ++c) {
      w->rest.insert(w->rest.end(), rig->rest_positions.begin(), rig->rest_positions.end());
      w->bones.insert(w->bones.end(), rig->skin_bones.begin(), rig->skin_bones.end());
      w->unorm.insert(w->unorm.end(), unorm.begin(), unorm.end());
    }
  }
  skin_against_roofline(state, *w, int(state.range(0)), state.range(1) != 0);
  state.counters["bones"] = double(w->palette.size());
}
BENCHMARK(BM_SkinRigAgainstRoofline)
    ->ArgNames({"threads", "partitioned"})
    ->ArgsProduct({{1, 2}, {0, 1}})
    ->Unit(benchmark::kMicrosecond)
    ->UseManualTime();
#endif

runtime::GpuContext* gpu() {
  static std::unique_ptr<runtime::GpuContext> ctx = [] {
    auto c = runtime::GpuContext::create();
    return c ? std::move(*c) : nullptr;
  }();
  return ctx.get();
}

void BM_SkinGpuCompute(benchmark::State& state) {
  runtime::GpuContext* ctx = gpu();
  if (!ctx) {
    state.SkipWithError("no GL 4.3 context");
    return;
  }
  const size_t V = size_t(state.range(0));
  const Workload& w = workload(V);
  auto skinner = runtime::GpuSkinner::create(*ctx, w.rest, w.bones, w.unorm, w.palette.size());
  if (!skinner) {
    state.SkipWithError(skinner.message().c_str());
    return;
  }
  std::vector<float> out(3 * V);
  const bool read_back = state.range(1) != 0;
  for (auto _ : state) {
    if (!skinner->dispatch(w.palette)) state.SkipWithError("dispatch failed");
    if (read_back && !skinner->read_back(out)) state.SkipWithError("read back failed");
  }
  set_vertices(state, V);
  state.SetLabel(ctx->renderer() + (read_back ? ", with read-back" : ""));
}
BENCHMARK(BM_SkinGpuCompute)->ArgsProduct({{10000, 100000, 1000000}, {0, 1}})->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_Palette30Bones(benchmark::State& state) {
  const Rig rig = test::chain_rig(64, 30, 48);
  runtime::Player player(rig);
  std::vector<runtime::Matrix3x4> palette(rig.bone_count());
  double t = 0;
  for (auto _ : state) {
    player.sample(t, runtime::PlaybackMode::kLoop, palette);
    t += 0.0123;
    benchmark::DoNotOptimize(palette.data());
  }
}
BENCHMARK(BM_Palette30Bones);

// A crossfade of two clips for 30 bones, per frame: two SamplingJobs, a BlendingJob and a
// LocalToModelJob that writes the palette (animation_jobs.h), on buffers owned here.
void BM_SampleAndBlendTwoClips30Bones(benchmark::State& state) {
  const Rig rig = test::two_clip_rig(64, 30, 48);
  const runtime::ClipLibrary clips(rig);
  const size_t J = rig.bone_count();
  std::vector<float> ra(4 * J), ta(3 * J), rb(4 * J), tb(3 * J), rl(4 * J), tl(3 * J), rm(4 * J), tm(3 * J);
  std::vector<runtime::Matrix3x4> palette(J);
  double t = 0;
  for (auto _ : state) {
    runtime::SamplingJob{&clips.clip(0), t, runtime::PlaybackMode::kLoop, ra, ta}.Run();
    runtime::SamplingJob{&clips.clip(1), t, runtime::PlaybackMode::kLoop, rb, tb}.Run();
    const float w = float(0.5 + 0.5 * std::sin(t));
    const runtime::BlendLayer layers[] = {{ra, ta, w}, {rb, tb, 1 - w}};
    runtime::BlendingJob{layers, rl, tl}.Run();
    runtime::LocalToModelJob{rig.parents, rig.joints, rl, tl, rm, tm, palette}.Run();
    t += 0.0123;
    benchmark::DoNotOptimize(palette.data());
  }
}
BENCHMARK(BM_SampleAndBlendTwoClips30Bones);

// Bytes of the file to the first skinned frame: load_rig, the player, unorm16 weights, one palette
// and one FastSkinningJob on the calling thread.
void BM_LoadAndFirstFrame(benchmark::State& state) {
  const char* path = std::getenv("OSSIFY_BENCH_RIG");
  if (!path) {
    state.SkipWithError("set OSSIFY_BENCH_RIG to an .oss file (bench/rig_file_table.sh writes horse-gallop)");
    return;
  }
  auto text = read_file(path);
  if (!text) {
    state.SkipWithError(text.message().c_str());
    return;
  }
  const std::vector<uint8_t> bytes(text->begin(), text->end());
  for (auto _ : state) {
    auto rig = load_rig(bytes);
    if (!rig) {
      state.SkipWithError(rig.message().c_str());
      break;
    }
    runtime::Player player(*rig);
    std::vector<runtime::Matrix3x4> palette(rig->bone_count());
    std::vector<uint16_t> unorm(rig->skin_weights.size());
    runtime::weights_to_unorm16(rig->skin_weights, unorm);
    std::vector<float> out(rig->rest_positions.size()), scratch(runtime::fast_skinning_scratch_floats(rig->bone_count()));
    player.sample(0, runtime::PlaybackMode::kClamp, palette);
    runtime::FastSkinningJob{palette, rig->rest_positions, rig->skin_bones, unorm, out, scratch}.Run();
    benchmark::DoNotOptimize(out.data());
  }
}
BENCHMARK(BM_LoadAndFirstFrame)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
