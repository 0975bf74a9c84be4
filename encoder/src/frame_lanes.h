// Four frames of one vertex in the lanes of AVX2 registers (private to the encoder).
#pragma once

#include <immintrin.h>

#include <cstddef>
#include <vector>

#include "cpu_features.h"
#include "transform_math.h"

namespace ossify::encoder::detail {

// F x J transforms (frame-major) laid out for the four-frame loops: R (F x J x 9, row-major
// rotations) and, where the CPU has AVX2 and there are at least four frames, M (J x 12 x F: entry
// e of bone j in frame k at (12 j + e) F + k, the 9 rotation entries then the translation), so
// that four frames of one entry are one load.
struct FrameTransforms {
  size_t J = 0, F = 0;
  std::vector<double> R, M;
};

inline FrameTransforms frame_transforms(const std::vector<RigidTransform>& tr, size_t J, size_t F) {
  FrameTransforms fr;
  fr.J = J, fr.F = F;
  fr.R = std::vector<double>(9 * F * J);
  for (size_t n = 0; n < F * J; ++n) rotation_matrix(tr[n], &fr.R[9 * n]);
  if (cpu_has_avx2() && F >= 4) {
    fr.M = std::vector<double>(J * 12 * F);
    for (size_t k = 0; k < F; ++k)
      for (size_t j = 0; j < J; ++j) {
        for (size_t e = 0; e < 9; ++e) fr.M[(12 * j + e) * F + k] = fr.R[9 * (k * J + j) + e];
        for (size_t c = 0; c < 3; ++c) fr.M[(12 * j + 9 + c) * F + k] = tr[k * J + j].translation[c];
      }
  }
  return fr;
}

// Vertex positions of four consecutive frames as doubles, one frame per lane: xyz[0] the x of
// frames k .. k+3, then y, then z. `p` points at the vertex's x in frame k; frames lie `step`
// floats apart. Four 16-byte loads and a transpose (AVX2 gathers measured slower): each load
// takes the vertex's x, y, z and the float after it, so `whole` must be false for the mesh's last
// vertex, where that float may lie past the end of the last frame.
__attribute__((target("avx2"), always_inline)) inline void four_frame_position(const float* p, size_t step, bool whole,
                                                                               __m256d xyz[3]) {
  if (whole) {
    __m128 r0 = _mm_loadu_ps(p), r1 = _mm_loadu_ps(p + step), r2 = _mm_loadu_ps(p + 2 * step), r3 = _mm_loadu_ps(p + 3 * step);
    _MM_TRANSPOSE4_PS(r0, r1, r2, r3);
    xyz[0] = _mm256_cvtps_pd(r0), xyz[1] = _mm256_cvtps_pd(r1), xyz[2] = _mm256_cvtps_pd(r2);
    return;
  }
  for (size_t c = 0; c < 3; ++c) xyz[c] = _mm256_cvtps_pd(_mm_setr_ps(p[c], p[step + c], p[2 * step + c], p[3 * step + c]));
}

// R_jk v + t_jk for frames k .. k+3, one frame per lane: y[c] = ((M_c0 v0 + M_c1 v1) + M_c2 v2) + t_c,
// apply()'s operations in its order with no fused multiply-add. `m` points at bone j's entries
// in FrameTransforms::M at frame k; v0..v2 hold the rest position's coordinates in every lane.
__attribute__((target("avx2"), always_inline)) inline void four_frame_apply(const double* m, size_t F, __m256d v0, __m256d v1,
                                                                            __m256d v2, __m256d y[3]) {
  for (size_t c = 0; c < 3; ++c) {
    __m256d r = _mm256_mul_pd(_mm256_loadu_pd(m + (3 * c) * F), v0);
    r = _mm256_add_pd(r, _mm256_mul_pd(_mm256_loadu_pd(m + (3 * c + 1) * F), v1));
    r = _mm256_add_pd(r, _mm256_mul_pd(_mm256_loadu_pd(m + (3 * c + 2) * F), v2));
    y[c] = _mm256_add_pd(r, _mm256_loadu_pd(m + (9 + c) * F));
  }
}

}  // namespace ossify::encoder::detail
