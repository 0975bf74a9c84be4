// Encoder hot loops. Run: build/release/bench/bench_encoder [--benchmark_filter=...]
// Dataset benchmarks read OSSIFY_EXTRACTED (a folder holding the extracted horse-gallop, cat-poses
// and lion-poses, e.g. build/release/data after the test fixture ran) and are skipped without it.
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <filesystem>
#include <random>

#include "ossify/encoder/face_clustering.h"
#include "ossify/encoder/rigid_record.h"
#include "ossify/formats/load_animation.h"

using namespace ossify;

namespace {

std::vector<std::array<double, 9>> random_matrices() {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<std::array<double, 9>> m(1024);
  for (auto& x : m) for (double& c : x) c = u(rng);
  return m;
}

void BM_HornLambdaNewton(benchmark::State& state) {
  auto m = random_matrices();
  size_t n = 0;
  for (auto _ : state) {
    const auto& x = m[n++ & 1023];
    double f = 0;
    for (double c : x) f += c * c;
    benchmark::DoNotOptimize(encoder::horn_lambda_max(x.data(), std::sqrt(3 * f)));
  }
}
BENCHMARK(BM_HornLambdaNewton);

void BM_HornLambdaEigen(benchmark::State& state) {
  auto m = random_matrices();
  size_t n = 0;
  for (auto _ : state) benchmark::DoNotOptimize(encoder::horn_lambda_max_eigen(m[n++ & 1023].data()));
}
BENCHMARK(BM_HornLambdaEigen);

void cluster_dataset(benchmark::State& state, const char* folder, int bones) {
  const char* root = std::getenv("OSSIFY_EXTRACTED");
  std::string dir = root ? std::string(root) + "/" + folder : "";
  if (dir.empty() || !std::filesystem::exists(dir)) {
    state.SkipWithError("set OSSIFY_EXTRACTED to the folder with the extracted datasets");
    return;
  }
  auto a = load_mesh_animation(dir);
  if (!a) { state.SkipWithError(a.message().c_str()); return; }
  for (auto _ : state) {
    auto r = encoder::cluster_faces(*a, {.target_clusters = bones});
    benchmark::DoNotOptimize(r);
  }
  // Triangle·poses clustered per second of wall time; the paper's rate is about 7e4 (14 µs each).
  state.counters["tri_poses_per_s"] =
      benchmark::Counter(double(a->triangle_count() * a->frame_count()), benchmark::Counter::kIsIterationInvariantRate);
}
void BM_ClusterHorseGallop29(benchmark::State& s) { cluster_dataset(s, "horse-gallop", 29); }
void BM_ClusterCat24(benchmark::State& s) { cluster_dataset(s, "cat-poses", 24); }
void BM_ClusterLion19(benchmark::State& s) { cluster_dataset(s, "lion-poses", 19); }
BENCHMARK(BM_ClusterHorseGallop29)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_ClusterCat24)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_ClusterLion19)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace

BENCHMARK_MAIN();
