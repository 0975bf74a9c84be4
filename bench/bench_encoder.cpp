// Encoder hot loops. Run: build/release/bench/bench_encoder [--benchmark_filter=...]
// Dataset benchmarks read OSSIFY_EXTRACTED (a folder holding the extracted horse-gallop, cat-poses,
// lion-poses and pdance, e.g. build/data from scripts/extract_data.sh) and are skipped without it.
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <filesystem>
#include <map>
#include <random>

#include <sys/resource.h>

#include "ossify/encoder/encode.h"
#include "ossify/encoder/face_clustering.h"
#include "ossify/encoder/rigid_record.h"
#include "ossify/formats/load_animation.h"
#include "ossify/formats/rig_file.h"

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

// Loads an extracted dataset once per process (the scaling benchmarks reuse it).
const MeshAnimation* dataset(benchmark::State& state, const char* folder) {
  static std::map<std::string, Result<MeshAnimation>> cache;
  const char* root = std::getenv("OSSIFY_EXTRACTED");
  std::string dir = root ? std::string(root) + "/" + folder : "";
  if (dir.empty() || !std::filesystem::exists(dir)) {
    state.SkipWithError("set OSSIFY_EXTRACTED to the folder with the extracted datasets");
    return nullptr;
  }
  auto it = cache.find(dir);
  if (it == cache.end()) it = cache.emplace(dir, load_mesh_animation(dir)).first;
  if (!it->second) {
    state.SkipWithError(it->second.message().c_str());
    return nullptr;
  }
  return &*it->second;
}

// The first `frames` frames of `a`.
MeshAnimation first_frames(const MeshAnimation& a, size_t frames) {
  MeshAnimation b = a;
  b.frames.resize(std::min(frames, a.frame_count()) * a.rest.size());
  return b;
}

// Every triangle split into 4 at its edge midpoints, in the rest pose and every frame.
MeshAnimation subdivided(const MeshAnimation& a) {
  MeshAnimation b;
  b.name = a.name + " subdivided";
  const size_t V = a.vertex_count(), F = a.frame_count();
  std::map<std::pair<uint32_t, uint32_t>, uint32_t> mid;
  std::vector<std::pair<uint32_t, uint32_t>> ends;
  auto midpoint = [&](uint32_t x, uint32_t y) {
    auto key = std::minmax(x, y);
    auto [it, fresh] = mid.try_emplace({key.first, key.second}, uint32_t(V + ends.size()));
    if (fresh) ends.push_back({key.first, key.second});
    return it->second;
  };
  for (size_t t = 0; t < a.triangle_count(); ++t) {
    const uint32_t* v = &a.triangles[3 * t];
    const uint32_t m01 = midpoint(v[0], v[1]), m12 = midpoint(v[1], v[2]), m20 = midpoint(v[2], v[0]);
    for (uint32_t x : {v[0], m01, m20, m01, v[1], m12, m20, m12, v[2], m01, m12, m20}) b.triangles.push_back(x);
  }
  auto extend = [&](std::span<const float> p, std::vector<float>& out) {
    out.insert(out.end(), p.begin(), p.end());
    for (auto [x, y] : ends)
      for (int c = 0; c < 3; ++c) out.push_back(0.5f * (p[3 * x + size_t(c)] + p[3 * y + size_t(c)]));
  };
  extend(a.rest, b.rest);
  for (size_t k = 0; k < F; ++k) extend(a.frame(k), b.frames);
  return b;
}

// `count` triangles, spread evenly over the mesh, each split into 3 at its centroid (in the rest
// pose and every frame): +2 triangles each, and no T-junction, so the mesh stays manifold.
MeshAnimation centroid_split(const MeshAnimation& a, size_t count) {
  MeshAnimation b = a;
  const size_t V = a.vertex_count(), F = a.frame_count(), T = a.triangle_count();
  count = std::min(count, T);
  std::vector<uint32_t> split;
  for (size_t n = 0; n < count; ++n) split.push_back(uint32_t(n * T / count));
  b.name = a.name + " centroid-split";
  b.triangles.clear();
  std::vector<char> is_split(T, 0);
  for (uint32_t t : split) is_split[t] = 1;
  uint32_t next = uint32_t(V);
  for (size_t t = 0; t < T; ++t) {
    const uint32_t* v = &a.triangles[3 * t];
    if (!is_split[t]) {
      b.triangles.insert(b.triangles.end(), v, v + 3);
      continue;
    }
    const uint32_t c = next++;
    for (uint32_t x : {v[0], v[1], c, v[1], v[2], c, v[2], v[0], c}) b.triangles.push_back(x);
  }
  auto extend = [&](std::span<const float> p, std::vector<float>& out) {
    out.insert(out.end(), p.begin(), p.end());
    for (uint32_t t : split)
      for (int d = 0; d < 3; ++d) {
        float s = 0;
        for (int m = 0; m < 3; ++m) s += p[3 * a.triangles[3 * t + size_t(m)] + size_t(d)];
        out.push_back(s / 3.0f);
      }
  };
  b.rest.clear();
  b.frames.clear();
  extend(a.rest, b.rest);
  for (size_t k = 0; k < F; ++k) extend(a.frame(k), b.frames);
  return b;
}

void cluster(benchmark::State& state, const MeshAnimation& a, int bones) {
  for (auto _ : state) {
    auto r = encoder::cluster_faces(a, {.target_clusters = bones});
    benchmark::DoNotOptimize(r);
  }
  // Triangle·poses clustered per second of wall time; the paper's rate is about 7e4 (14 µs each).
  state.counters["tri_poses_per_s"] =
      benchmark::Counter(double(a.triangle_count() * a.frame_count()), benchmark::Counter::kIsIterationInvariantRate);
  state.counters["triangles"] = double(a.triangle_count());
  state.counters["frames"] = double(a.frame_count());
}

void cluster_dataset(benchmark::State& state, const char* folder, int bones) {
  const MeshAnimation* a = dataset(state, folder);
  if (!a) return;
  cluster(state, *a, bones);
}

// Near-linear growth in triangles x frames: horse-gallop with its first 12, 24 and 48 frames, and
// subdivided once (67,372 triangles).
void BM_ClusterHorseFrames(benchmark::State& state) {
  const MeshAnimation* a = dataset(state, "horse-gallop");
  if (!a) return;
  cluster(state, first_frames(*a, size_t(state.range(0))), 29);
}
BENCHMARK(BM_ClusterHorseFrames)->Arg(12)->Arg(24)->Arg(48)->Unit(benchmark::kMillisecond)->Iterations(3);
void BM_ClusterHorseSubdivided(benchmark::State& state) {
  const MeshAnimation* a = dataset(state, "horse-gallop");
  if (!a) return;
  cluster(state, subdivided(*a), 29);
}
BENCHMARK(BM_ClusterHorseSubdivided)->Unit(benchmark::kMillisecond)->Iterations(3);

// The whole encoder (clustering, skin weights, refinement, skeleton; no file reading or writing)
// at 30 bones on horse-gallop and on it subdivided once: 67,372 triangles x 48 frames, the size
// class of DESIGN.md §8's elephant target (85k faces, 48 frames, < 5 s; BM_EncodeHorse85kFaces30
// below is that size). Counters: each stage's
// seconds, erms, and the process's peak resident memory so far (so run it alone:
// --benchmark_filter=BM_EncodeHorse).
void encode_case(benchmark::State& state, const MeshAnimation& a, int reseed_rounds = encoder::EncodeOptions{}.reseed_rounds) {
  encoder::EncodeResult last;
  encoder::EncodeOptions options;
  options.bones = 30;
  options.reseed_rounds = reseed_rounds;
  for (auto _ : state) {
    auto r = encoder::encode(a, options);
    if (!r) {
      state.SkipWithError(r.message().c_str());
      return;
    }
    last = std::move(*r);
  }
  state.counters["clustering_s"] = last.time.clustering;
  state.counters["skinning_s"] = last.time.skinning;
  state.counters["refine_s"] = last.time.refine;
  state.counters["erms"] = last.metrics.erms;
  state.counters["refine_iterations"] = last.refine.iterations;
  state.counters["polish_s"] = last.time.polish;
  if (reseed_rounds > 0) state.counters["reseed_s"] = last.time.reseed;
  if (last.idle_restarts) state.counters["idle_restarts_s"] = last.time.idle_restarts;
  state.counters["triangles"] = double(a.triangle_count());
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  state.counters["peak_rss_MB"] = double(usage.ru_maxrss) / 1024.0;
}
void BM_EncodeHorseGallop30(benchmark::State& state) {
  const MeshAnimation* a = dataset(state, "horse-gallop");
  if (a) encode_case(state, *a);
}
BENCHMARK(BM_EncodeHorseGallop30)->Unit(benchmark::kMillisecond)->Iterations(1)->UseRealTime();
// Without the default round of bone re-seeding (--reseed 0), for the comparison: the default
// above is DESIGN.md §8's erms <= 1.0 at 30 bones in under 1 s.
void BM_EncodeHorseGallop30NoReseed(benchmark::State& state) {
  const MeshAnimation* a = dataset(state, "horse-gallop");
  if (a) encode_case(state, *a, 0);
}
BENCHMARK(BM_EncodeHorseGallop30NoReseed)->Unit(benchmark::kMillisecond)->Iterations(1)->UseRealTime();
void BM_EncodeHorseSubdivided30(benchmark::State& state) {
  const MeshAnimation* a = dataset(state, "horse-gallop");
  if (a) encode_case(state, subdivided(*a));
}
BENCHMARK(BM_EncodeHorseSubdivided30)->Unit(benchmark::kMillisecond)->Iterations(1)->UseRealTime();
// DESIGN.md §8's elephant size itself: the subdivided horse with 8,800 of its triangles split at
// their centroids, 84,972 triangles x 48 frames.
void BM_EncodeHorse85kFaces30(benchmark::State& state) {
  const MeshAnimation* a = dataset(state, "horse-gallop");
  if (a) encode_case(state, centroid_split(subdivided(*a), 8800));
}
BENCHMARK(BM_EncodeHorse85kFaces30)->Unit(benchmark::kMillisecond)->Iterations(1)->UseRealTime();
void BM_EncodeHorse85kFaces30NoReseed(benchmark::State& state) {
  const MeshAnimation* a = dataset(state, "horse-gallop");
  if (a) encode_case(state, centroid_split(subdivided(*a), 8800), 0);
}
BENCHMARK(BM_EncodeHorse85kFaces30NoReseed)->Unit(benchmark::kMillisecond)->Iterations(1)->UseRealTime();

// The writer's search for the smallest file within 2% of the float rig's erms (what `encode -o`
// runs after the encoder) on a dataset's rig, encoded once per process, with the stored rigs
// measured on 1 and 2 threads; the file is the same at either count. Most of the search is
// measuring, so rows with many frames gain most (pdance: 201).
void file_search(benchmark::State& state, const char* folder, int bones) {
  const MeshAnimation* a = dataset(state, folder);
  if (!a) return;
  static std::map<std::string, Rig> rigs;
  const std::string key = std::string(folder) + "/" + std::to_string(bones);
  if (!rigs.count(key)) {
    encoder::EncodeOptions options;
    options.bones = bones;
    auto r = encoder::encode(*a, options);
    if (!r) {
      state.SkipWithError(r.message().c_str());
      return;
    }
    rigs[key] = std::move(r->rig);
  }
  size_t bytes = 0;
  for (auto _ : state) {
    auto file = encode_rig_file_smallest_within_budget(rigs[key], *a, 0.02, false, int(state.range(0)));
    if (!file) {
      state.SkipWithError(file.message().c_str());
      return;
    }
    bytes = file->bytes.size();
  }
  state.counters["file_bytes"] = double(bytes);
}
void BM_FileSearchHorseGallop30(benchmark::State& s) { file_search(s, "horse-gallop", 30); }
void BM_FileSearchPdance24(benchmark::State& s) { file_search(s, "pdance", 24); }
BENCHMARK(BM_FileSearchHorseGallop30)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(3)->UseRealTime();
BENCHMARK(BM_FileSearchPdance24)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(3)->UseRealTime();

void BM_ClusterHorseGallop29(benchmark::State& s) { cluster_dataset(s, "horse-gallop", 29); }
void BM_ClusterCat24(benchmark::State& s) { cluster_dataset(s, "cat-poses", 24); }
void BM_ClusterLion19(benchmark::State& s) { cluster_dataset(s, "lion-poses", 19); }
BENCHMARK(BM_ClusterHorseGallop29)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_ClusterCat24)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_ClusterLion19)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace

BENCHMARK_MAIN();
