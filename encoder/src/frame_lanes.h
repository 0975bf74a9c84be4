// Four frames of one vertex in the lanes of AVX2 registers (private to the encoder).
#pragma once

#include <immintrin.h>

#include <cstddef>

namespace ossify::encoder::detail {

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

}  // namespace ossify::encoder::detail
