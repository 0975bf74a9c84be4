#include "ossify/runtime/fast_skinning_job.h"

#include <algorithm>
#include <array>
#include <cmath>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define OSSIFY_X86 1
#endif

namespace ossify::runtime {
namespace {

// Scratch layout per bone: columns (c0 | c1) then (c2 | t), each column (x, y, z, 0).
void repack_palette(std::span<const Matrix3x4> palette, float* out) {
  for (size_t j = 0; j < palette.size(); ++j) {
    const float* m = palette[j].m;
    float* o = out + kFastSkinningScratchPerBone * j;
    for (int c = 0; c < 4; ++c) {
      for (int r = 0; r < 3; ++r) o[4 * c + r] = m[4 * r + c];
      o[4 * c + 3] = 0;
    }
    // Only the first 16 floats are used by the scalar loop; the second 16 keep 32-float strides.
    std::fill(o + 16, o + 32, 0.0f);
  }
}

void skin_scalar(const float* packed, uint32_t max_bone, const float* pos, const uint16_t* bones, const uint16_t* weights,
                 float* out, size_t begin, size_t end) {
  for (size_t i = begin; i < end; ++i) {
    const float x = pos[3 * i], y = pos[3 * i + 1], z = pos[3 * i + 2];
    float o[3] = {0, 0, 0};
    for (int s = 0; s < 4; ++s) {
      const float w = float(weights[4 * i + size_t(s)]) * (1.0f / 65535.0f);
      const float* m = packed + kFastSkinningScratchPerBone * std::min<uint32_t>(bones[4 * i + size_t(s)], max_bone);
      for (int r = 0; r < 3; ++r) o[r] += w * (m[r] * x + m[4 + r] * y + m[8 + r] * z + m[12 + r]);
    }
    for (int r = 0; r < 3; ++r) out[3 * i + size_t(r)] = o[r];
  }
}

#ifdef OSSIFY_X86
// Per vertex: blend the four bones' (c0|c1) and (c2|t) column pairs with broadcast weights, as two
// independent pairs summed at the end (a short dependency chain), multiply by (x x x x | y y y y)
// and (z z z z | 1 1 1 1), and add the halves.
__attribute__((target("avx2,fma"))) inline __m128 skin_one_avx2(const float* packed, uint32_t max_bone, __m256 p_xyz,
                                                                const uint16_t* b, const uint16_t* wq) {
  // Weights to float, then each broadcast across a register by one permute.
  const __m256 w = _mm256_castps128_ps256(_mm_mul_ps(
      _mm_cvtepi32_ps(_mm_cvtepu16_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(wq)))), _mm_set1_ps(1.0f / 65535.0f)));
  const __m256 w0 = _mm256_permutevar8x32_ps(w, _mm256_set1_epi32(0));
  const __m256 w1 = _mm256_permutevar8x32_ps(w, _mm256_set1_epi32(1));
  const __m256 w2 = _mm256_permutevar8x32_ps(w, _mm256_set1_epi32(2));
  const __m256 w3 = _mm256_permutevar8x32_ps(w, _mm256_set1_epi32(3));
  const float* m0 = packed + kFastSkinningScratchPerBone * std::min<uint32_t>(b[0], max_bone);
  const float* m1 = packed + kFastSkinningScratchPerBone * std::min<uint32_t>(b[1], max_bone);
  const float* m2 = packed + kFastSkinningScratchPerBone * std::min<uint32_t>(b[2], max_bone);
  const float* m3 = packed + kFastSkinningScratchPerBone * std::min<uint32_t>(b[3], max_bone);
  const __m256 c01 = _mm256_add_ps(_mm256_fmadd_ps(w1, _mm256_loadu_ps(m1), _mm256_mul_ps(w0, _mm256_loadu_ps(m0))),
                                   _mm256_fmadd_ps(w3, _mm256_loadu_ps(m3), _mm256_mul_ps(w2, _mm256_loadu_ps(m2))));
  const __m256 c2t = _mm256_add_ps(_mm256_fmadd_ps(w1, _mm256_loadu_ps(m1 + 8), _mm256_mul_ps(w0, _mm256_loadu_ps(m0 + 8))),
                                   _mm256_fmadd_ps(w3, _mm256_loadu_ps(m3 + 8), _mm256_mul_ps(w2, _mm256_loadu_ps(m2 + 8))));
  // (x x x x | y y y y) and (z z z z | 1 1 1 1) from one (x y z ·) register.
  const __m256 xy = _mm256_permutevar8x32_ps(p_xyz, _mm256_setr_epi32(0, 0, 0, 0, 1, 1, 1, 1));
  const __m256 z1 = _mm256_blend_ps(_mm256_permutevar8x32_ps(p_xyz, _mm256_set1_epi32(2)), _mm256_set1_ps(1.0f), 0xf0);
  const __m256 acc = _mm256_fmadd_ps(c2t, z1, _mm256_mul_ps(c01, xy));
  return _mm_add_ps(_mm256_castps256_ps128(acc), _mm256_extractf128_ps(acc, 1));
}

__attribute__((target("avx2,fma"))) void skin_avx2(const float* packed, uint32_t max_bone, const float* pos,
                                                   const uint16_t* bones, const uint16_t* weights, float* out,
                                                   size_t begin, size_t end) {
  size_t i = begin;
  // Every vertex but the last reads 16 bytes of positions (its own 12 and the next one's x), and
  // stores 16 (the fourth lane is overwritten by the next vertex).
  for (; i + 1 < end; ++i) {
    const __m256 p = _mm256_castps128_ps256(_mm_loadu_ps(pos + 3 * i));
    _mm_storeu_ps(out + 3 * i, skin_one_avx2(packed, max_bone, p, bones + 4 * i, weights + 4 * i));
  }
  if (i < end) {
    const __m256 p = _mm256_castps128_ps256(_mm_setr_ps(pos[3 * i], pos[3 * i + 1], pos[3 * i + 2], 0.0f));
    const __m128 r = skin_one_avx2(packed, max_bone, p, bones + 4 * i, weights + 4 * i);
    _mm_storel_pi(reinterpret_cast<__m64*>(out + 3 * i), r);
    _mm_store_ss(out + 3 * i + 2, _mm_movehl_ps(r, r));
  }
}

bool has_avx2_fma() {
  static const bool yes = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return yes;
}
#endif

}  // namespace

const char* FastSkinningJob::Isa() {
#ifdef OSSIFY_X86
  if (has_avx2_fma()) return "avx2+fma";
#endif
  return "scalar";
}

bool FastSkinningJob::Validate() const {
  const size_t V = rest_positions.size() / 3;
  return !palette.empty() && rest_positions.size() == 3 * V && out_positions.size() == 3 * V && bones.size() == 4 * V &&
         weights.size() == 4 * V && scratch.size() >= kFastSkinningScratchPerBone * palette.size();
}

bool FastSkinningJob::Run() const {
  if (!Validate()) return false;
  repack_palette(palette, scratch.data());
  const size_t V = rest_positions.size() / 3;
  const uint32_t max_bone = uint32_t(palette.size() - 1);
  auto kernel = skin_scalar;
#ifdef OSSIFY_X86
  if (has_avx2_fma()) kernel = skin_avx2;
#endif
  const float* packed = scratch.data();
  auto range = [&](size_t b, size_t e) {
    kernel(packed, max_bone, rest_positions.data(), bones.data(), weights.data(), out_positions.data(), b, e);
  };
  if (pool && pool->threads() > 1 && V >= 4096)
    pool->run(V, range);
  else
    range(0, V);
  return true;
}

}  // namespace ossify::runtime
