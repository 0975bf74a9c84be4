// The runtime's per-frame calls allocate nothing (ozz's rule, and issue 7's for the player): this
// binary replaces the global operator new with one that counts, and each call is counted after a
// first call, on one thread and with a worker pool.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <new>
#include <random>
#include <vector>

#include "ossify/runtime/animation_jobs.h"
#include "ossify/runtime/fast_skinning_job.h"
#include "ossify/runtime/player.h"
#include "ossify/runtime/skin_partition.h"
#include "ossify/runtime/skinning_job.h"
#include "ossify/runtime/worker_pool.h"
#include "rig_fixture.h"

namespace {
std::atomic<size_t> g_allocations{0};

void* counted(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
}  // namespace

void* operator new(std::size_t n) { return counted(n); }
void* operator new[](std::size_t n) { return counted(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

namespace ossify {
namespace {

// Allocations made by `f`, called `times` times after one call that is not counted.
template <class F>
size_t allocations_of(F&& f, int times = 50) {
  f();
  const size_t before = g_allocations.load();
  for (int n = 0; n < times; ++n) f();
  return g_allocations.load() - before;
}

// The counter is live: an allocation the compiler cannot drop (its pointer escapes to a volatile)
// is counted once per call.
TEST(HotPath, TheCounterSeesAnAllocation) {
  static int* volatile kept = nullptr;
  EXPECT_EQ(allocations_of([] {
              kept = new int[16];
              delete[] kept;
            }),
            50u);
}

TEST(HotPath, SamplingAllocatesNothing) {
  const Rig rig = test::chain_rig(40, 12, 30);
  runtime::Player player(rig);
  std::vector<runtime::Matrix3x4> palette(player.bone_count());
  double t = 0;
  EXPECT_EQ(allocations_of([&] {
              for (runtime::PlaybackMode mode : {runtime::PlaybackMode::kClamp, runtime::PlaybackMode::kLoop})
                ASSERT_TRUE(player.sample(t, mode, palette));
              t += 0.37;  // between frames, and past the end
            }),
            0u);
}

// A crossfade of two clips, every frame: two samplings, one blend, one local-to-model with the
// palette, on caller-owned buffers.
TEST(HotPath, SamplingBlendingAndLocalToModelAllocateNothing) {
  const Rig rig = test::two_clip_rig(40, 12, 30);
  const runtime::ClipLibrary clips(rig);
  const size_t J = rig.bone_count();
  std::vector<float> ra(4 * J), ta(3 * J), rb(4 * J), tb(3 * J), rl(4 * J), tl(3 * J), rm(4 * J), tm(3 * J);
  std::vector<runtime::Matrix3x4> palette(J);
  double t = 0;
  EXPECT_EQ(allocations_of([&] {
              runtime::SamplingJob a{&clips.clip(0), t, runtime::PlaybackMode::kLoop, ra, ta};
              runtime::SamplingJob b{&clips.clip(1), t, runtime::PlaybackMode::kClamp, rb, tb};
              ASSERT_TRUE(a.Run() && b.Run());
              const runtime::BlendLayer layers[] = {{ra, ta, 0.7f}, {rb, tb, 0.3f}};
              ASSERT_TRUE((runtime::BlendingJob{layers, rl, tl}.Run()));
              ASSERT_TRUE((runtime::LocalToModelJob{rig.parents, rig.joints, rl, tl, rm, tm, palette}.Run()));
              t += 0.37;
            }),
            0u);
}

struct Skin {
  std::vector<runtime::Matrix3x4> palette;
  std::vector<float> rest, out;
  std::vector<uint16_t> bones, unorm;
  std::vector<float> weights;
};

// V vertices, J bones; each vertex's bones follow the vertex order (as a mesh ordered for the
// vertex cache has them), so that a partition has long runs.
Skin coherent_skin(size_t V, size_t J) {
  Skin s;
  std::mt19937 rng(uint32_t(V + J));
  std::uniform_real_distribution<float> u(-1, 1);
  s.palette.resize(J);
  for (auto& m : s.palette)
    for (float& x : m.m) x = u(rng);
  s.rest.resize(3 * V);
  for (float& x : s.rest) x = u(rng);
  s.out.resize(3 * V);
  s.bones.resize(4 * V);
  s.weights.resize(4 * V);
  for (size_t i = 0; i < V; ++i) {
    float sum = 0;
    for (size_t k = 0; k < 4; ++k) {
      s.bones[4 * i + k] = uint16_t((i / 64 + 3 * k) % J);
      s.weights[4 * i + k] = 0.1f + std::fabs(u(rng));
      sum += s.weights[4 * i + k];
    }
    for (size_t k = 0; k < 4; ++k) s.weights[4 * i + k] /= sum;
  }
  s.unorm.resize(4 * V);
  runtime::weights_to_unorm16(s.weights, s.unorm);
  return s;
}

TEST(HotPath, SkinningJobsAllocateNothing) {
  for (size_t J : {30u, 64u, 128u}) {
    SCOPED_TRACE(J);
    const size_t V = 20000;
    Skin s = coherent_skin(V, J);
    runtime::SkinningJob reference{s.palette, s.rest, s.bones, s.weights, s.out};
    EXPECT_EQ(allocations_of([&] { ASSERT_TRUE(reference.Run()); }, 5), 0u);
    std::vector<float> scratch(runtime::fast_skinning_scratch_floats(J));
    const runtime::SkinPartition partition = runtime::partition_skin(s.bones, s.unorm, J);
    for (int threads : {1, 2}) {
      runtime::WorkerPool pool(threads);
      for (const runtime::SkinPartition* p : {static_cast<const runtime::SkinPartition*>(nullptr), &partition}) {
        runtime::FastSkinningJob job{s.palette, s.rest, s.bones, s.unorm, s.out, scratch, &pool};
        job.partition = p;
        if (p && J > 32 && runtime::FastSkinningJob::Resolve(runtime::SkinningIsa::kBest) == runtime::SkinningIsa::kAvx512) {
          EXPECT_TRUE(job.UsesPartition()) << "the partitioned loop is the one measured";
        }
        EXPECT_EQ(allocations_of([&] { ASSERT_TRUE(job.Run()); }), 0u)
            << threads << " threads, " << runtime::FastSkinningJob::KernelName(job.isa, J, job.UsesPartition());
      }
    }
  }
}

}  // namespace
}  // namespace ossify
