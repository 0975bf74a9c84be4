#include "ossify/encoder/refinement.h"

#include <immintrin.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <optional>

#include "cpu_features.h"
#include "frame_bone_sums.h"
#include "frame_lanes.h"
#include "parallel.h"
#include "transform_math.h"
#include "transform_newton.h"
#include "weight_steps.h"

namespace ossify::encoder {

namespace {

// Frame k's squared error, vertex by vertex in index order, as skinning_squared_error defines it.
double frame_squared_error(const MeshAnimation& a, const SkinWeights& skin, const std::vector<RigidTransform>& tr,
                           const detail::FrameTransforms& fr, size_t k) {
  const size_t V = a.vertex_count(), J = fr.J;
  const float* f = a.frame(k).data();
  double e = 0;
  for (size_t i = 0; i < V; ++i) {
    double p[3] = {0, 0, 0};
    for (int s = 0; s < 4; ++s) {
      double w = skin.weights[4 * i + size_t(s)];
      if (w == 0) continue;
      uint16_t j = skin.bones[4 * i + size_t(s)];
      double y[3];
      detail::apply(&fr.R[9 * (k * J + j)], tr[k * J + j], &a.rest[3 * i], y);
      for (int c = 0; c < 3; ++c) p[c] += w * y[c];
    }
    for (int c = 0; c < 3; ++c) e += (p[c] - f[3 * i + size_t(c)]) * (p[c] - f[3 * i + size_t(c)]);
  }
  return e;
}

// Four frames at once, one per lane, with frame_squared_error's operations in its order (no
// fused multiply-adds: the target has none), so each lane's sum is that frame's, bit for bit.
// The lanes share every vertex's bones and weights; fr.M holds four frames of an entry in one load.
__attribute__((target("avx2"))) void four_frame_squared_errors(const MeshAnimation& a, const SkinWeights& skin,
                                                               const detail::FrameTransforms& fr, size_t k, double* out) {
  const size_t V = a.vertex_count(), F = fr.F;
  const float* f0 = a.frame(k).data();
  const size_t step = a.rest.size();  // one frame, in floats
  __m256d e = _mm256_setzero_pd();
  for (size_t i = 0; i < V; ++i) {
    const __m256d v0 = _mm256_set1_pd(double(a.rest[3 * i])), v1 = _mm256_set1_pd(double(a.rest[3 * i + 1])),
                  v2 = _mm256_set1_pd(double(a.rest[3 * i + 2]));
    __m256d p[3] = {_mm256_setzero_pd(), _mm256_setzero_pd(), _mm256_setzero_pd()};
    for (int s = 0; s < 4; ++s) {
      const double w = skin.weights[4 * i + size_t(s)];
      if (w == 0) continue;
      const __m256d ws = _mm256_set1_pd(w);
      __m256d y[3];
      detail::four_frame_apply(&fr.M[12 * size_t(skin.bones[4 * i + size_t(s)]) * F + k], F, v0, v1, v2, y);
      for (int c = 0; c < 3; ++c) p[c] = _mm256_add_pd(p[c], _mm256_mul_pd(ws, y[c]));
    }
    __m256d target[3];
    detail::four_frame_position(f0 + 3 * i, step, i + 1 < V, target);
    for (int c = 0; c < 3; ++c) {
      const __m256d d = _mm256_sub_pd(p[c], target[c]);
      e = _mm256_add_pd(e, _mm256_mul_pd(d, d));
    }
  }
  _mm256_storeu_pd(out, e);
}

// D_jk = Σ_i w_ij v_ik ṽ_iᵀ (3x4, row-major, into D: F x J x 12) for frames k .. k+3, one frame
// per lane: every entry adds its vertices in index order, with the scalar loop's operations
// ((w v_ikc) ṽ_ix, no fused multiply-add), so each frame's sums are that loop's, bit for bit.
__attribute__((target("avx2"))) void four_frame_bone_sums(const MeshAnimation& a, const SkinWeights& skin, size_t J, size_t k,
                                                          std::vector<double>& acc, double* D) {
  const size_t V = a.vertex_count();
  acc.assign(J * 12 * 4, 0.0);  // entry e of bone j, frame k + l at (12 j + e) 4 + l
  const float* f0 = a.frame(k).data();
  const size_t step = a.rest.size();
  for (size_t i = 0; i < V; ++i) {
    const __m256d v0 = _mm256_set1_pd(double(a.rest[3 * i])), v1 = _mm256_set1_pd(double(a.rest[3 * i + 1])),
                  v2 = _mm256_set1_pd(double(a.rest[3 * i + 2]));
    __m256d f[3];
    detail::four_frame_position(f0 + 3 * i, step, i + 1 < V, f);
    for (int s = 0; s < 4; ++s) {
      const double w = skin.weights[4 * i + size_t(s)];
      if (w <= 0) continue;
      double* d = &acc[size_t(skin.bones[4 * i + size_t(s)]) * 48];
      const __m256d ws = _mm256_set1_pd(w);
      for (int c = 0; c < 3; ++c) {
        const __m256d wp = _mm256_mul_pd(ws, f[c]);
        double* row = d + 16 * c;
        _mm256_storeu_pd(row, _mm256_add_pd(_mm256_loadu_pd(row), _mm256_mul_pd(wp, v0)));
        _mm256_storeu_pd(row + 4, _mm256_add_pd(_mm256_loadu_pd(row + 4), _mm256_mul_pd(wp, v1)));
        _mm256_storeu_pd(row + 8, _mm256_add_pd(_mm256_loadu_pd(row + 8), _mm256_mul_pd(wp, v2)));
        _mm256_storeu_pd(row + 12, _mm256_add_pd(_mm256_loadu_pd(row + 12), wp));  // ṽ_i's 1: wp · 1 is wp
      }
    }
  }
  for (size_t l = 0; l < 4; ++l)
    for (size_t j = 0; j < J; ++j)
      for (size_t e = 0; e < 12; ++e) D[((k + l) * J + j) * 12 + e] = acc[(j * 12 + e) * 4 + l];
}

}  // namespace

namespace detail {

std::vector<double> frame_bone_sums(const MeshAnimation& a, const SkinWeights& skin, size_t J, int threads) {
  // Threads take ranges of frames, and each slot adds (w v_ik) ⊗ ṽ_i into its bone's row; each
  // entry sums its vertices in index order. D is frame-major, so that each thread writes one block
  // of memory (bone-major rows put every bone's boundary row between two threads on a shared
  // cache line). The scalar loop goes block of vertices by block, frame by frame within a block:
  // the frame's positions are then read in order and the block's weights and the frame's J rows
  // stay in L1 (a vertex's frames lie a frame's size apart, and reading them vertex by vertex was
  // bound by cache misses).
  const size_t V = a.vertex_count(), F = a.frame_count();
  std::vector<double> D(F * J * 12, 0.0);
  constexpr size_t kVertexBlock = 128;
  auto scalar_frames = [&](size_t kb, size_t ke) {
    for (size_t ib = 0; ib < V; ib += kVertexBlock) {
      const size_t ie = std::min(V, ib + kVertexBlock);
      for (size_t k = kb; k < ke; ++k) {
        const float* f = a.frame(k).data();
        double* Dk = &D[k * J * 12];
        for (size_t i = ib; i < ie; ++i) {
          const double v[4] = {a.rest[3 * i], a.rest[3 * i + 1], a.rest[3 * i + 2], 1.0};
          for (int s = 0; s < 4; ++s) {
            const double w = skin.weights[4 * i + size_t(s)];
            if (w <= 0) continue;
            double* d = &Dk[size_t(skin.bones[4 * i + size_t(s)]) * 12];
            for (int c = 0; c < 3; ++c) {
              const double wp = w * double(f[3 * i + size_t(c)]);
              for (int x = 0; x < 4; ++x) d[4 * c + x] += wp * v[x];
            }
          }
        }
      }
    }
  };
  // Four frames per register where the CPU has AVX2 (the same sums, see four_frame_bone_sums),
  // the frames past the last group of four by the loop above.
  const bool wide = detail::cpu_has_avx2();
  const size_t grouped = wide ? F / 4 * 4 : 0;
  detail::parallel_for(grouped / 4, threads, [&](size_t gb, size_t ge) {
    std::vector<double> acc;
    for (size_t g = gb; g < ge; ++g) four_frame_bone_sums(a, skin, J, 4 * g, acc, D.data());
  }, 1);
  detail::parallel_for(F - grouped, threads, [&](size_t kb, size_t ke) { scalar_frames(grouped + kb, grouped + ke); }, 1);
  return D;
}

}  // namespace detail

double skinning_squared_error(const MeshAnimation& a, const SkinWeights& skin, const std::vector<RigidTransform>& tr,
                              size_t J, int threads) {
  const size_t F = a.frame_count();
  std::vector<double> per_frame(F, 0.0);
  // Groups of four frames (the last group may be shorter) split across the threads.
  const detail::FrameTransforms fr = detail::frame_transforms(tr, J, F);
  detail::parallel_for((F + 3) / 4, threads, [&](size_t gb, size_t ge) {
    for (size_t k = 4 * gb; k < std::min(F, 4 * ge);) {
      if (!fr.M.empty() && k + 4 <= F) {
        four_frame_squared_errors(a, skin, fr, k, &per_frame[k]);
        k += 4;
      } else {
        per_frame[k] = frame_squared_error(a, skin, tr, fr, k);
        ++k;
      }
    }
  }, 1);
  double total = 0;
  for (double e : per_frame) total += e;
  return total;
}

namespace {

// Step (a): every bone's transform in every frame, one bone at a time (Gauss-Seidel), each the
// exact minimiser given the others. Frames are independent, so they run in parallel.
//
// Bone j's fit in frame k is the weighted Horn problem min Σ_i ‖w_ij T ṽ_i − r_i‖², with
// ṽ_i = (v_i, 1) and r_i = v_ik − Σ_{j'≠j} w_ij' T_j'k ṽ_i what the other bones leave. Its record
// needs only Σ_i w_ij r_i ṽ_iᵀ (3x4) and Σ_i w_ij² ṽ_i ṽ_iᵀ, and the first is
//   D_jk − Σ_{j'≠j} T_j'k C_j'j,  D_jk = Σ_i w_ij v_ik ṽ_iᵀ (3x4),  C_j'j = Σ_i w_ij' w_ij ṽ_i ṽ_iᵀ (4x4),
// where C is frame-free and non-zero only for bones that share a vertex. So one pass over the
// vertices (for D) replaces the three sweeps per bone and frame over the bone's members that
// re-evaluating the residual took, and each bone's update costs a few small products.
void update_transforms(const MeshAnimation& a, const SkinWeights& skin, size_t J, std::vector<RigidTransform>& tr,
                       int threads) {
  const size_t V = a.vertex_count(), F = a.frame_count();
  // C (J x J x 16, row-major 4x4) over the pairs that share a vertex, and those pairs per bone.
  // Threads take ranges of rows j (each entry still sums its vertices in index order).
  std::vector<double> C(J * J * 16, 0.0);
  std::vector<char> shares(J * J, 0);
  detail::parallel_for(J, threads, [&](size_t jb, size_t je) {
    for (size_t i = 0; i < V; ++i) {
      const double v[4] = {a.rest[3 * i], a.rest[3 * i + 1], a.rest[3 * i + 2], 1.0};
      double vv[16];
      bool mine = false;
      for (int s = 0; s < 4; ++s) {
        const size_t j = skin.bones[4 * i + size_t(s)];
        mine |= skin.weights[4 * i + size_t(s)] > 0 && j >= jb && j < je;
      }
      if (!mine) continue;
      for (int x = 0; x < 4; ++x)
        for (int y = 0; y < 4; ++y) vv[4 * x + y] = v[x] * v[y];
      for (int s = 0; s < 4; ++s) {
        const double ws = skin.weights[4 * i + size_t(s)];
        if (ws <= 0) continue;
        const size_t js = skin.bones[4 * i + size_t(s)];
        if (js < jb || js >= je) continue;
        for (int q = 0; q < 4; ++q) {
          const double wq = skin.weights[4 * i + size_t(q)];
          if (wq <= 0) continue;
          const size_t jq = skin.bones[4 * i + size_t(q)];
          double* c = &C[16 * (js * J + jq)];
          for (int n = 0; n < 16; ++n) c[n] += ws * wq * vv[n];
          shares[js * J + jq] = 1;
        }
      }
    }
  }, 1);
  std::vector<std::vector<uint32_t>> partners(J);  // j' != j sharing a vertex with j
  for (size_t j = 0; j < J; ++j)
    for (size_t q = 0; q < J; ++q)
      if (q != j && shares[j * J + q]) partners[j].push_back(uint32_t(q));
  const std::vector<double> D = detail::frame_bone_sums(a, skin, J, threads);
  detail::parallel_for(F, threads, [&](size_t kb, size_t ke) {
    std::vector<double> T(12 * J);  // frame k's current T_jk = [R | t], row-major 3x4
    for (size_t k = kb; k < ke; ++k) {
      for (size_t j = 0; j < J; ++j) detail::matrix3x4(tr[k * J + j], &T[12 * j]);
      for (size_t j = 0; j < J; ++j) {
        const double* Cjj = &C[16 * (j * J + j)];
        if (!(Cjj[15] > 0)) continue;  // no vertex carries this bone
        double S[12];
        std::copy(&D[(k * J + j) * 12], &D[(k * J + j) * 12] + 12, S);
        for (uint32_t q : partners[j]) {
          const double* Tq = &T[12 * size_t(q)];
          const double* Cq = &C[16 * (size_t(q) * J + j)];
          for (int c = 0; c < 3; ++c)
            for (int x = 0; x < 4; ++x)
              S[4 * c + x] -= Tq[4 * c] * Cq[x] + Tq[4 * c + 1] * Cq[4 + x] + Tq[4 * c + 2] * Cq[8 + x] + Tq[4 * c + 3] * Cq[12 + x];
        }
        RigidRecord rec{};  // q is not needed for the transform
        rec.area = Cjj[15];
        for (int c = 0; c < 3; ++c) rec.p0[c] = Cjj[4 * c + 3], rec.pk[c] = S[4 * c + 3];
        for (int x = 0; x < 3; ++x)
          for (int y = 0; y < 3; ++y) rec.m[3 * x + y] = S[4 * y + x];
        const RigidTransform fresh = rigid_transform(rec);
        tr[k * J + j] = fresh;
        detail::matrix3x4(fresh, &T[12 * j]);
      }
    }
  }, 1);
}

}  // namespace

// Each triangle goes to the bone with the most weight over its three vertices, so the locality
// rule's seeds follow the bones as the refinement moves them. A bone that would lose every
// triangle keeps its old ones: with no seeds, locality would strip all of its weights.
std::vector<uint32_t> relabel_triangles(const MeshAnimation& a, const SkinWeights& skin, size_t J,
                                        const std::vector<uint32_t>& old, int threads) {
  const size_t T = a.triangle_count();
  std::vector<uint32_t> lab(T);
  detail::parallel_for(T, threads, [&](size_t fb, size_t fe) {
    for (size_t f = fb; f < fe; ++f) {
      uint16_t b[12];
      double w[12];
      int n = 0;
      for (int m = 0; m < 3; ++m) {
        size_t v = a.triangles[3 * f + size_t(m)];
        for (int s = 0; s < 4; ++s) {
          double x = skin.weights[4 * v + size_t(s)];
          if (x <= 0) continue;
          uint16_t j = skin.bones[4 * v + size_t(s)];
          int at = 0;
          while (at < n && b[at] != j) ++at;
          if (at == n) b[n] = j, w[n] = 0, ++n;
          w[at] += x;
        }
      }
      uint32_t best = old[f];
      double most = -1;
      for (int c = 0; c < n; ++c)
        if (w[c] > most || (w[c] == most && b[c] < best)) most = w[c], best = b[c];
      lab[f] = best;
    }
  }, 1024);
  std::vector<size_t> count(J, 0);
  for (size_t f = 0; f < T; ++f) ++count[lab[f]];
  for (size_t f = 0; f < T; ++f)
    if (count[old[f]] == 0) lab[f] = old[f];
  return lab;
}

namespace {

// Weight steps that would raise the error (with the new labels and with the old) in a row before
// a loop without the support-keeping fallback gives up. Near convergence the next steps fail too,
// each costing two weight solves, for no measurable gain (docs/encoder.md). The retry with the old
// labels still runs.
constexpr int kMaxFailedWeightSteps = 1;

// The extrapolation's bounds (RefineOptions::extrapolate): no weight loses more than a quarter of
// its value in one try, and the factor stays at most 16 (docs/encoder.md).
constexpr double kExtrapolationFloor = 0.75;
constexpr double kMaxExtrapolation = 16.0;

// The weight half of a support step, after the transform step moved `tr` from `saved`: every
// vertex's weights refitted on the bones it already has. Returns the new error, or, where rounding
// made it higher than `current` (each half is a minimiser), restores `saved` and the old weights
// and returns nothing.
std::optional<double> refit_step(const MeshAnimation& a, size_t J, std::vector<RigidTransform>& tr, SkinWeights& skin,
                                 const std::vector<RigidTransform>& saved, double current, int threads) {
  const SkinWeights before = skin;
  refit_weights_on_support(a, J, tr, skin, threads);
  const double next = skinning_squared_error(a, skin, tr, J, threads);
  if (next <= current) return next;
  tr = saved, skin = before;
  return std::nullopt;
}

// One alternation loop from the current state: (a) the transforms, then (b) the weights, with
// locality if `so` enforces it: a full weight step every support_steps + 1 iterations, support
// steps between. Appends the error after each iteration to `trace`.
Result<int> alternate(const MeshAnimation& a, std::vector<uint32_t>& labels, size_t J, std::vector<RigidTransform>& tr,
                      SkinWeights& skin, const SkinningOptions& so, const MeshEdges* edges, int max_iterations, int support_steps, double min_gain,
                      bool support_fallback, bool merge_failed, double& current, std::vector<double>& trace,
                      const ProgressFn& progress,
                      double progress_from, double progress_span, RefineStop& why, double stop_at = 0,
                      bool* stopped = nullptr, bool* resumable = nullptr, double* extrapolation = nullptr) {
  const int threads = so.threads;
  int iterations = 0, failed = 0;
  // The last full weight step: its iteration and the error after it (the input state at first).
  int last_full = -1;
  double last_full_error = current;
  why = max_iterations > 0 ? RefineStop::kIterationCap : RefineStop::kNotRun;
  for (int it = 0; it < max_iterations; ++it) {
    if (progress && !progress("refine", progress_from + progress_span * double(it) / double(max_iterations)))
      return Error{a.name + ": refinement cancelled"};
    const std::vector<RigidTransform> saved = tr;
    update_transforms(a, skin, J, tr, threads);
    if (support_steps > 0 && it % (support_steps + 1) != 0) {
      // A support step: the weights re-solved on the bones each vertex already has. It costs a
      // fraction of a full step (no candidates, no support search, no locality rounds, which it
      // cannot break), and lets the transforms and weights settle between full steps.
      const double next = refit_step(a, J, tr, skin, saved, current, threads).value_or(current);
      trace.push_back(next);
      iterations = it + 1;
      current = next;
      continue;
    }
    std::vector<uint32_t> lab = so.enforce_locality ? relabel_triangles(a, skin, J, labels, threads) : labels;
    SkinWeights next_skin = solve_skin_weights(a, lab, J, tr, so, &skin, edges);
    double next = skinning_squared_error(a, next_skin, tr, J, threads);
    if (!(next <= current) && so.enforce_locality) {
      // The moved labels can strand weights that the old ones kept valid: try those.
      lab = labels;
      next_skin = solve_skin_weights(a, lab, J, tr, so, &skin, edges);
      next = skinning_squared_error(a, next_skin, tr, J, threads);
    }
    if (!(next <= current) && so.enforce_locality && merge_failed && edges) {
      // Both failed because vertices lost a bone's path when others dropped it: keep the new
      // weights where they fit better and the rule allows (lab is `labels` here).
      SkinWeights merged;
      if (detail::merge_weight_steps(a, lab, J, *edges, tr, skin, next_skin, merged, threads) > 0) {
        const double e = skinning_squared_error(a, merged, tr, J, threads);
        if (e < current) next = e, next_skin = std::move(merged);
      }
    }
    if (next <= current && extrapolation) {
      SkinWeights on = detail::extrapolate_weights(next_skin, skin, *extrapolation, kExtrapolationFloor);
      std::vector<RigidTransform> on_tr = tr;
      update_transforms(a, on, J, on_tr, threads);
      const double e = skinning_squared_error(a, on, on_tr, J, threads);
      if (e < next) {
        next = e, next_skin = std::move(on), tr = std::move(on_tr);
        *extrapolation = std::min(*extrapolation * 1.5, kMaxExtrapolation);
      } else {
        *extrapolation = std::max(*extrapolation * 0.5, 1.0);
      }
    }
    if (next <= current) {
      skin = std::move(next_skin);
      labels = std::move(lab);
      failed = 0;
    } else {
      // Neither the support search for at most 4 influences nor the locality rule is a
      // minimiser, but the transform step is (exact Gauss-Seidel per bone), and so is a weight
      // step that keeps every vertex's bones (which cannot break locality): keep the first, and
      // with `support_fallback` take the second too.
      SkinWeights before_refit;
      if (support_fallback) before_refit = skin, refit_weights_on_support(a, J, tr, skin, threads);
      ++failed;
      next = skinning_squared_error(a, skin, tr, J, threads);
      if (!(next <= current)) {  // rounding on a converged fit: keep the state as it was
        tr = saved, next = current;
        if (support_fallback) skin = std::move(before_refit);
      }
    }
    trace.push_back(next);
    iterations = it + 1;
    // The gain per iteration since the last full step: support steps alone would stall, so the
    // stopping rule judges the whole cycle.
    const double gain = last_full_error > 0 ? (last_full_error - next) / last_full_error / double(it - last_full) : 0.0;
    last_full = it, last_full_error = next;
    current = next;
    // A failed step's small gain says little about the next full step; failures end the loop.
    if (support_fallback ? gain < min_gain : (failed >= kMaxFailedWeightSteps || (failed == 0 && gain < min_gain))) {
      why = !support_fallback && failed > 0 ? RefineStop::kWeightStepFailed : RefineStop::kConverged;
      break;
    }
    // After a kept full step, the next iteration starts from nothing but the state: a new loop
    // from it (last full step "before" it, no failures) runs the same iterations.
    if (stop_at > 0 && failed == 0 && support_steps == 0 && !support_fallback && current <= stop_at) {
      if (stopped) *stopped = true;
      why = RefineStop::kReachedError;
      break;
    }
  }
  if (resumable) *resumable = iterations > 0 && failed == 0 && support_steps == 0 && !support_fallback;
  return iterations;
}

// Each transform of `now` moved on by `factor` times its change from `old` (same size): the
// translation linearly, the quaternion along its difference from `old`'s on the same hemisphere,
// then normalised. Cheap beside a transform sweep; the next polish step's sweep refits whatever
// it moved.
std::vector<RigidTransform> extrapolate_transforms(const std::vector<RigidTransform>& now, const std::vector<RigidTransform>& old,
                                                   double factor) {
  std::vector<RigidTransform> out = now;
  for (size_t n = 0; n < now.size(); ++n) {
    double dot = 0, q[4], norm = 0;
    for (size_t c = 0; c < 4; ++c) dot += now[n].quat[c] * old[n].quat[c];
    const double side = dot < 0 ? -1.0 : 1.0;
    for (size_t c = 0; c < 4; ++c) q[c] = now[n].quat[c] + factor * (now[n].quat[c] - side * old[n].quat[c]), norm += q[c] * q[c];
    norm = std::sqrt(norm);
    if (norm > 0)
      for (size_t c = 0; c < 4; ++c) out[n].quat[c] = q[c] / norm;
    for (size_t c = 0; c < 3; ++c) out[n].translation[c] = now[n].translation[c] + factor * (now[n].translation[c] - old[n].translation[c]);
  }
  return out;
}

// A bone spreads one ring of vertices per growth pass (a vertex takes only what a neighbour
// carried before the pass), and a pass costs about a sixth of a polish step; past two the gain
// is under 0.1% (docs/encoder.md).
constexpr int kGrowthPassesPerPolishStep = 2;

// fit_transforms' Newton steps end below this relative gain per step: the frame's fit is then
// converged far past what its float tracks store.
constexpr double kNewtonMinGain = 1e-9;

}  // namespace

Result<TransformFit> fit_transforms(const MeshAnimation& a, const SkinWeights& skin, size_t J, int max_sweeps,
                                    double min_relative_improvement, int threads, int newton_steps) {
  const size_t V = a.vertex_count(), F = a.frame_count();
  if (skin.bones.size() != 4 * V || skin.weights.size() != 4 * V) return Error{"the skin does not match the animation's vertices"};
  for (uint16_t j : skin.bones)
    if (j >= J) return Error{"the skin names bone " + std::to_string(j) + " of " + std::to_string(J)};
  TransformFit out;
  out.transforms.assign(F * J, RigidTransform{});
  // The start: each bone's rigid fit to the vertices it carries, weighted by their weights.
  detail::parallel_for(F, threads, [&](size_t kb, size_t ke) {
    std::vector<RigidRecord> rec(J);
    for (size_t k = kb; k < ke; ++k) {
      std::fill(rec.begin(), rec.end(), RigidRecord{});
      const auto f = a.frame(k);
      for (size_t i = 0; i < V; ++i)
        for (int s = 0; s < 4; ++s) {
          const double w = skin.weights[4 * i + size_t(s)];
          if (w <= 0) continue;
          RigidRecord& r = rec[skin.bones[4 * i + size_t(s)]];
          const double p0[3] = {a.rest[3 * i], a.rest[3 * i + 1], a.rest[3 * i + 2]};
          const double pk[3] = {f[3 * i], f[3 * i + 1], f[3 * i + 2]};
          r.area += w;
          for (int c = 0; c < 3; ++c) r.p0[c] += w * p0[c], r.pk[c] += w * pk[c];
          for (int x = 0; x < 3; ++x)
            for (int y = 0; y < 3; ++y) r.m[3 * x + y] += w * p0[x] * pk[y];
        }
      for (size_t j = 0; j < J; ++j) out.transforms[k * J + j] = rigid_transform(rec[j]);
    }
  }, 1);
  out.squared_error.push_back(skinning_squared_error(a, skin, out.transforms, J, threads));
  for (int sweep = 0; sweep < max_sweeps; ++sweep) {
    update_transforms(a, skin, J, out.transforms, threads);
    const double e = skinning_squared_error(a, skin, out.transforms, J, threads);
    const double prev = out.squared_error.back();
    out.squared_error.push_back(e);
    ++out.sweeps;
    if (!(prev - e > min_relative_improvement * prev)) break;
  }
  if (newton_steps > 0) {
    std::vector<double> per_frame(F);
    std::vector<int> steps(F);
    detail::parallel_for(F, threads, [&](size_t kb, size_t ke) {
      for (size_t k = kb; k < ke; ++k) {
        const detail::NewtonFrameFit fit = detail::newton_frame_fit(a, skin, J, k, &out.transforms[k * J], newton_steps, kNewtonMinGain);
        per_frame[k] = fit.squared_error, steps[k] = fit.steps;
      }
    }, 1);
    double total = 0;
    for (double e : per_frame) total += e;
    out.squared_error.push_back(total);
    out.newton_steps = F > 0 ? *std::max_element(steps.begin(), steps.end()) : 0;
  }
  return out;
}

const char* refine_stop_name(RefineStop stop) {
  switch (stop) {
    case RefineStop::kNotRun: return "not_run";
    case RefineStop::kConverged: return "converged";
    case RefineStop::kWeightStepFailed: return "weight_step_failed";
    case RefineStop::kIterationCap: return "iteration_cap";
    case RefineStop::kReachedError: return "reached_error";
  }
  return "not_run";
}

Result<PolishReport> polish_rig(const MeshAnimation& a, size_t J, std::vector<RigidTransform>& tr, SkinWeights& skin,
                                int max_iterations, double min_gain, int threads, const ProgressFn& progress,
                                int grow_to_influences, bool extrapolate) {
  PolishReport report;
  double factor = 1.0;  // the extrapolation's, as in the refinement's loop
  double current = skinning_squared_error(a, skin, tr, J, threads);
  report.squared_error.push_back(current);
  const bool grow = grow_to_influences > 1;
  const MeshEdges edges = grow ? mesh_edges(a, threads) : MeshEdges{};
  for (int it = 0; it < max_iterations; ++it) {
    if (progress && !progress("polish", double(it) / double(max_iterations))) return Error{a.name + ": polish cancelled"};
    const std::vector<RigidTransform> saved = tr;
    const SkinWeights before = skin;
    update_transforms(a, skin, J, tr, threads);
    refit_weights_on_support(a, J, tr, skin, threads);
    size_t grown = 0;
    for (int pass = 0; grow && pass < kGrowthPassesPerPolishStep; ++pass) {
      const size_t n = grow_weights_from_neighbours(a, J, tr, skin, edges, grow_to_influences, threads);
      grown += n;
      if (n == 0) break;
    }
    double next = skinning_squared_error(a, skin, tr, J, threads);
    if (extrapolate && next <= current) {
      // The whole step carried on, weights and transforms alike: kept only where that fits better.
      // It keeps every vertex's bones, so the step's invariants hold.
      SkinWeights on = detail::extrapolate_weights(skin, before, factor, kExtrapolationFloor);
      std::vector<RigidTransform> on_tr = extrapolate_transforms(tr, saved, factor);
      const double e = skinning_squared_error(a, on, on_tr, J, threads);
      if (e < next) {
        next = e, skin = std::move(on), tr = std::move(on_tr);
        factor = std::min(factor * 1.5, kMaxExtrapolation);
        ++report.extrapolated;
      } else {
        factor = std::max(factor * 0.5, 1.0);
      }
    }
    if (!(next <= current)) {  // each half is a minimiser: only rounding gets here
      tr = saved, skin = before;
      break;
    }
    report.grown += grown;
    report.squared_error.push_back(next);
    report.iterations = it + 1;
    const double gain = current > 0 ? (current - next) / current : 0.0;
    current = next;
    if (gain < min_gain) break;
  }
  if (progress) progress("polish", 1.0);
  return report;
}

Result<RefineReport> refine_rig(const MeshAnimation& a, std::vector<uint32_t>& labels, size_t J,
                                std::vector<RigidTransform>& tr, SkinWeights& skin, const RefineOptions& o,
                                const ProgressFn& progress) {
  RefineReport report;
  report.extrapolation = o.extrapolation_start;
  const int threads = o.skinning.threads;
  double current = skinning_squared_error(a, skin, tr, J, threads);
  report.squared_error.push_back(current);
  if (o.max_iterations == 0) return report;
  const bool local = o.skinning.enforce_locality;
  // Every weight step walks the same mesh edges (with locality) or reads their piece bridges
  // (the candidates): build them once.
  const MeshEdges edges = mesh_edges(a, threads);
  const bool free_phase = local && !o.thorough && o.free_phase_iterations > 0;
  if (!local || o.thorough || free_phase) {
    // Phase 1, without locality: the bones settle where the unconstrained fit wants them.
    SkinningOptions free = o.skinning;
    free.enforce_locality = false;
    std::vector<uint32_t> free_labels = labels;
    std::vector<RigidTransform> free_tr = tr;
    SkinWeights free_skin = skin;
    double free_error = current;
    double free_factor = 1.0;  // phase 1's own extrapolation (a loop with locality resumes phase 2 only)
    report.unconstrained_error.push_back(free_error);
    auto n = alternate(a, free_labels, J, free_tr, free_skin, free, &edges, free_phase ? o.free_phase_iterations : o.max_iterations,
                       o.support_steps, o.min_relative_improvement, o.thorough, o.merge_failed_steps, free_error,
                       report.unconstrained_error, progress,
                       0.0, local ? 0.5 : 1.0, report.stop, local ? 0.0 : o.stop_at_error, &report.stopped_at_error,
                       &report.resumable, !o.extrapolate ? nullptr : local ? &free_factor : &report.extrapolation);
    if (!n) return n.error();
    report.unconstrained_iterations = *n;
    if (!local) {
      labels = std::move(free_labels), tr = std::move(free_tr), skin = std::move(free_skin);
      report.squared_error = report.unconstrained_error;
      report.iterations = *n;
      if (progress) progress("refine", 1.0);
      return report;
    }
    // Project onto the locality rule (validate the weights, refit the transforms), and start the
    // second phase from whichever of that and the input state fits better. The loop without
    // locality never relabels the triangles, and the rule seeds each bone at its triangles: give
    // each triangle to the bone that now carries it most first, or a bone that moved in phase 1
    // loses every weight away from where it started.
    free_labels = relabel_triangles(a, free_skin, J, free_labels, threads);
    SkinWeights projected = solve_skin_weights(a, free_labels, J, free_tr, o.skinning, &free_skin, &edges);
    update_transforms(a, projected, J, free_tr, threads);
    const double projected_error = skinning_squared_error(a, projected, free_tr, J, threads);
    if (projected_error < current) {
      labels = std::move(free_labels), tr = std::move(free_tr), skin = std::move(projected);
      current = projected_error;
      report.squared_error.push_back(current);
    }
  }
  // Phase 2, with locality inside the loop, so that the transforms adapt to the valid weights.
  const double from = o.thorough || free_phase ? 0.5 : 0.0;
  auto n = alternate(a, labels, J, tr, skin, o.skinning, &edges, o.max_iterations, o.support_steps, o.min_relative_improvement,
                     o.thorough, o.merge_failed_steps, current,
                     report.squared_error, progress, from, 1.0 - from, report.stop, free_phase ? 0.0 : o.stop_at_error,
                     &report.stopped_at_error, &report.resumable, o.extrapolate ? &report.extrapolation : nullptr);
  if (!n) return n.error();
  report.iterations = *n;
  if (free_phase) report.resumable = false;  // another call would run the free phase again
  if (progress) progress("refine", 1.0);
  return report;
}

}  // namespace ossify::encoder
