#include "ossify/runtime/fast_skinning_job.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define OSSIFY_X86 1
#endif

namespace ossify::runtime {
namespace {

constexpr size_t kSlotFloats = 32;  // per bone, in the per-vertex-matrix layout
constexpr size_t kMaxTableBones = 64;

// Scratch layout per bone: a 32-float slot whose 16 used floats, columns (c0 | c1) then (c2 | t)
// with each column (x, y, z, 0), start at the same offset in every slot. The offset puts them on a
// 64-byte boundary, so every bone's matrix is one cache line (and one AVX-512 load), whatever the
// caller's allocation. Returns the first bone's matrix.
float* repack_palette(std::span<const Matrix3x4> palette, std::span<float> scratch) {
  const uintptr_t address = reinterpret_cast<uintptr_t>(scratch.data());
  const size_t offset = ((64 - address % 64) % 64) / sizeof(float);  // <= 15 floats: float* is 4-aligned
  float* const first = scratch.data() + offset;
  for (size_t j = 0; j < palette.size(); ++j) {
    const float* m = palette[j].m;
    float* o = first + kSlotFloats * j;
    for (int c = 0; c < 4; ++c) {
      for (int r = 0; r < 3; ++r) o[4 * c + r] = m[4 * r + c];
      o[4 * c + 3] = 0;
    }
  }
  return first;
}

void skin_scalar(const float* packed, uint32_t max_bone, const float* pos, const uint16_t* bones, const uint16_t* weights,
                 float* out, size_t begin, size_t end) {
  for (size_t i = begin; i < end; ++i) {
    const float x = pos[3 * i], y = pos[3 * i + 1], z = pos[3 * i + 2];
    float o[3] = {0, 0, 0};
    for (int s = 0; s < 4; ++s) {
      const float w = float(weights[4 * i + size_t(s)]) * (1.0f / 65535.0f);
      const float* m = packed + kSlotFloats * std::min<uint32_t>(bones[4 * i + size_t(s)], max_bone);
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
  const float* m0 = packed + kSlotFloats * std::min<uint32_t>(b[0], max_bone);
  const float* m1 = packed + kSlotFloats * std::min<uint32_t>(b[1], max_bone);
  const float* m2 = packed + kSlotFloats * std::min<uint32_t>(b[2], max_bone);
  const float* m3 = packed + kSlotFloats * std::min<uint32_t>(b[3], max_bone);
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

bool has_avx512() {
  static const bool yes = has_avx2_fma() && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
                          __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl");
  return yes;
}

// Four vertices at a time, each bone's whole matrix in one 16-float register: blend the four
// matrices with broadcast weights, multiply by (x x x x y y y y z z z z 1 1 1 1), then one 4x4
// transpose of 128-bit lanes sums the four vertices' columns together. The bone offsets and float
// weights of a block of vertices are converted first, in bulk, into a small stack buffer: read
// back long after they were written, they cost one load each instead of shuffles, and the blend
// is left with loads and FMAs only.
// GCC 12's own AVX-512 headers start conversions from _mm512_undefined_*(), which its
// -Wmaybe-uninitialized flags (GCC bug 105593); nothing here reads an undefined lane.
#pragma GCC diagnostic push
#if !defined(__clang__)  // clang has no such warning (and warns about the unknown name)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
// Four vertices (k .. k+3 of the block): blend each one's four matrices with broadcast weights,
// multiply by (x x x x y y y y z z z z 1 1 1 1), then sum the four vertices' columns at once by a
// 4x4 transpose of 128-bit lanes: lanes 4v..4v+3 of the result are vertex v's (x, y, z, ·).
__attribute__((target("avx512f,avx512bw,avx512dq,avx512vl,avx2,fma"), always_inline)) inline __m512 group4(
    const char* base, const uint32_t* offset, const float* weight, size_t k, __m512 p, const __m512i* spread, __m512 ones) {
  __m512 r[4];
#pragma GCC unroll 4
  for (int v = 0; v < 4; ++v) {
    const uint32_t* o = offset + 4 * k + 4 * size_t(v);
    const float* w = weight + 4 * k + 4 * size_t(v);
    // Two offsets per 64-bit load: one load fewer per two influences.
    uint64_t o01, o23;
    std::memcpy(&o01, o, 8);
    std::memcpy(&o23, o + 2, 8);
    const __m512 m0 = _mm512_load_ps(reinterpret_cast<const float*>(base + uint32_t(o01)));
    const __m512 m1 = _mm512_load_ps(reinterpret_cast<const float*>(base + (o01 >> 32)));
    const __m512 m2 = _mm512_load_ps(reinterpret_cast<const float*>(base + uint32_t(o23)));
    const __m512 m3 = _mm512_load_ps(reinterpret_cast<const float*>(base + (o23 >> 32)));
    const __m512 m01 = _mm512_fmadd_ps(_mm512_set1_ps(w[1]), m1, _mm512_mul_ps(_mm512_set1_ps(w[0]), m0));
    const __m512 m23 = _mm512_fmadd_ps(_mm512_set1_ps(w[3]), m3, _mm512_mul_ps(_mm512_set1_ps(w[2]), m2));
    r[v] = _mm512_mul_ps(_mm512_add_ps(m01, m23), _mm512_permutex2var_ps(p, spread[v], ones));
  }
  // Lanes (c0·x | c1·y | c2·z | t) per vertex; sum them across the four vertices at once.
  const __m512 s0 = _mm512_add_ps(_mm512_shuffle_f32x4(r[0], r[1], _MM_SHUFFLE(1, 0, 1, 0)),
                                  _mm512_shuffle_f32x4(r[0], r[1], _MM_SHUFFLE(3, 2, 3, 2)));
  const __m512 s1 = _mm512_add_ps(_mm512_shuffle_f32x4(r[2], r[3], _MM_SHUFFLE(1, 0, 1, 0)),
                                  _mm512_shuffle_f32x4(r[2], r[3], _MM_SHUFFLE(3, 2, 3, 2)));
  return _mm512_add_ps(_mm512_shuffle_f32x4(s0, s1, _MM_SHUFFLE(2, 0, 2, 0)), _mm512_shuffle_f32x4(s0, s1, _MM_SHUFFLE(3, 1, 3, 1)));
}

__attribute__((target("avx512f,avx512bw,avx512dq,avx512vl,avx2,fma"))) void skin_avx512(
    const float* packed, uint32_t max_bone, const float* pos, const uint16_t* bones, const uint16_t* weights, float* out,
    size_t begin, size_t end) {
  constexpr size_t kBlock = 64;  // vertices converted at once
  constexpr size_t kPrefetchAhead = 2 * kBlock;
  alignas(64) uint32_t offset[4 * kBlock];  // byte offset of each influence's matrix from `packed`
  alignas(64) float weight[4 * kBlock];
  const char* const base = reinterpret_cast<const char*>(packed);
  const __m512 ones = _mm512_set1_ps(1.0f), unit = _mm512_set1_ps(1.0f / 65535.0f);
  const __m256i last = _mm256_set1_epi16(int16_t(uint16_t(std::min<uint32_t>(max_bone, 0xffff))));
  // Vertex v's (x, y, z) spread over the four lanes of the columns, and 1 under the translation.
  const __m512i spread[4] = {_mm512_setr_epi32(0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 16, 16, 16, 16),
                             _mm512_setr_epi32(3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 16, 16, 16, 16),
                             _mm512_setr_epi32(6, 6, 6, 6, 7, 7, 7, 7, 8, 8, 8, 8, 16, 16, 16, 16),
                             _mm512_setr_epi32(9, 9, 9, 9, 10, 10, 10, 10, 11, 11, 11, 11, 16, 16, 16, 16)};
  const __m512i compact = _mm512_setr_epi32(0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, 15, 15, 15, 15);
  constexpr __mmask16 kTwelve = 0x0fff;  // 4 vertices x 3 floats
  // Sixteen vertices' (x, y, z) from four groups' (x, y, z, ·) lanes, 16 floats per register pair.
  const __m512i pack[3] = {_mm512_setr_epi32(0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, 16, 17, 18, 20),
                           _mm512_setr_epi32(5, 6, 8, 9, 10, 12, 13, 14, 16, 17, 18, 20, 21, 22, 24, 25),
                           _mm512_setr_epi32(10, 12, 13, 14, 16, 17, 18, 20, 21, 22, 24, 25, 26, 28, 29, 30)};
  size_t i = begin;
  while (end - i >= 4) {
    const size_t n = std::min(kBlock, (end - i) & ~size_t(3));
    // Two blocks ahead, ask for the inputs: at a million vertices they come from DRAM, and the
    // hardware prefetchers alone, with four streams, leave the loop waiting (measured 265 against
    // 410 M vertices/s on one thread).
    if (end - i >= kPrefetchAhead + kBlock) {
      const char* p = reinterpret_cast<const char*>(pos + 3 * (i + kPrefetchAhead));
      const char* b = reinterpret_cast<const char*>(bones + 4 * (i + kPrefetchAhead));
      const char* w = reinterpret_cast<const char*>(weights + 4 * (i + kPrefetchAhead));
      for (size_t line = 0; line < 12 * kBlock; line += 64) _mm_prefetch(p + line, _MM_HINT_T0);
      for (size_t line = 0; line < 8 * kBlock; line += 64) _mm_prefetch(b + line, _MM_HINT_T0), _mm_prefetch(w + line, _MM_HINT_T0);
    }
    for (size_t k = 0; k < n; k += 4) {
      const __m256i b = _mm256_min_epu16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(bones + 4 * (i + k))), last);
      _mm512_store_si512(offset + 4 * k, _mm512_slli_epi32(_mm512_cvtepu16_epi32(b), 7));  // 32 floats per slot
      const __m256i w = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(weights + 4 * (i + k)));
      _mm512_store_ps(weight + 4 * k, _mm512_mul_ps(_mm512_cvtepi32_ps(_mm512_cvtepu16_epi32(w)), unit));
    }
    size_t k = 0;
    // Sixteen vertices at a time where their 16-float position loads stay inside the range: their
    // 48 output floats leave as three whole stores, two-register permutes packing the four
    // groups' (x, y, z, ·) lanes. One 16-float store per 4 vertices, each crossing a cache line
    // and overlapping the next, held the loop back.
    for (; k + 16 <= n && i + k + 18 <= end; k += 16) {
      const float* pk = pos + 3 * (i + k);
      const __m512 g0 = group4(base, offset, weight, k, _mm512_loadu_ps(pk), spread, ones);
      const __m512 g1 = group4(base, offset, weight, k + 4, _mm512_loadu_ps(pk + 12), spread, ones);
      const __m512 g2 = group4(base, offset, weight, k + 8, _mm512_loadu_ps(pk + 24), spread, ones);
      const __m512 g3 = group4(base, offset, weight, k + 12, _mm512_loadu_ps(pk + 36), spread, ones);
      float* ok = out + 3 * (i + k);
      _mm512_storeu_ps(ok, _mm512_permutex2var_ps(g0, pack[0], g1));
      _mm512_storeu_ps(ok + 16, _mm512_permutex2var_ps(g1, pack[1], g2));
      _mm512_storeu_ps(ok + 32, _mm512_permutex2var_ps(g2, pack[2], g3));
    }
    for (; k < n; k += 4) {
      // Whole 16-float loads and stores reach 4 floats past the group: safe (inside this range,
      // and rewritten by the next group) unless the range ends within 2 vertices.
      const bool whole = i + k + 6 <= end;
      const __m512 p = whole ? _mm512_loadu_ps(pos + 3 * (i + k)) : _mm512_maskz_loadu_ps(kTwelve, pos + 3 * (i + k));
      const __m512 sum = group4(base, offset, weight, k, p, spread, ones);
      if (whole)
        _mm512_storeu_ps(out + 3 * (i + k), _mm512_permutexvar_ps(compact, sum));
      else
        _mm512_mask_storeu_ps(out + 3 * (i + k), kTwelve, _mm512_permutexvar_ps(compact, sum));
    }
    i += n;
  }
  if (i < end) skin_avx2(packed, max_bone, pos, bones, weights, out, i, end);
}

// The lookup loops, for palettes of at most 64 bones: sixteen or thirty-two vertices at a time in
// SoA form, every matrix entry fetched for all of them by in-register permutes from a table of
// that entry across the bones, instead of one load per vertex and bone. On AVX-512 a two-register
// float permute looks 32 floats up in one instruction, so up to 32 bones an entry costs one
// shuffle per 16 vertices: 1.7-1.8x the per-vertex-matrix loop at 30 bones, measured. Up to 64
// bones the tables are split into 16-bit halves (see skin32_words). Beyond 64 bones the
// per-vertex-matrix loop above is faster.
//
// Scratch layout up to 32 bones: 12 tables (the row-major 3x4 entries), each 32 floats (entry e of
// bone j at [32 e + j]), scaled by 1/65535 so that the unorm16 weights multiply in unconverted;
// bones past J are zero. The tables start on a 64-byte boundary. Returns the first table.
float* build_tables(std::span<const Matrix3x4> palette, std::span<float> scratch) {
  const uintptr_t address = reinterpret_cast<uintptr_t>(scratch.data());
  float* const first = scratch.data() + ((64 - address % 64) % 64) / sizeof(float);
  std::fill(first, first + 12 * 32, 0.0f);
  for (size_t j = 0; j < palette.size(); ++j)
    for (size_t e = 0; e < 12; ++e) first[32 * e + j] = palette[j].m[e] * (1.0f / 65535.0f);
  return first;
}

// Entry table t looked up for the four influences' indices; the table's two registers are loaded
// once for all four. The permute reads an index's low 5 bits only.
__attribute__((target("avx512f,avx512bw,avx512dq,avx512vl,fma"), always_inline)) inline void lookup4(const float* t,
                                                                                                const __m512i idx[4],
                                                                                                __m512 m[4]) {
  const __m512 t0 = _mm512_load_ps(t), t1 = _mm512_load_ps(t + 16);
  for (int k = 0; k < 4; ++k) m[k] = _mm512_permutex2var_ps(t0, idx[k], t1);
}

// Sixteen vertices' (x y z)·16 positions as x, y and z registers: lanes from the first two
// registers, then the third.
__attribute__((target("avx512f,avx512bw,avx512dq,avx512vl,fma"), always_inline)) inline void deinterleave16(
    const float* pos, __m512& x, __m512& y, __m512& z) {
  const __m512i x0 = _mm512_setr_epi32(0, 3, 6, 9, 12, 15, 18, 21, 24, 27, 30, 0, 0, 0, 0, 0);
  const __m512i x1 = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 17, 20, 23, 26, 29);
  const __m512i y0 = _mm512_setr_epi32(1, 4, 7, 10, 13, 16, 19, 22, 25, 28, 31, 0, 0, 0, 0, 0);
  const __m512i y1 = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 18, 21, 24, 27, 30);
  const __m512i z0 = _mm512_setr_epi32(2, 5, 8, 11, 14, 17, 20, 23, 26, 29, 0, 0, 0, 0, 0, 0);
  const __m512i z1 = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 16, 19, 22, 25, 28, 31);
  const __m512 a = _mm512_loadu_ps(pos), b = _mm512_loadu_ps(pos + 16), c = _mm512_loadu_ps(pos + 32);
  x = _mm512_permutex2var_ps(_mm512_permutex2var_ps(a, x0, b), x1, c);
  y = _mm512_permutex2var_ps(_mm512_permutex2var_ps(a, y0, b), y1, c);
  z = _mm512_permutex2var_ps(_mm512_permutex2var_ps(a, z0, b), z1, c);
}

// Sixteen vertices' bone indices (clamped to `last`) and unorm16 weights, one register per
// influence slot. A vertex's four 16-bit values are two dwords, (v0 | v1 << 16) and (v2 | v3 << 16).
__attribute__((target("avx512f,avx512bw,avx512dq,avx512vl,fma"), always_inline)) inline void load_skin16(
    const uint16_t* bones, const uint16_t* weights, __m512i last, __m512i idx[4], __m512 u[4]) {
  const __m512i even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
  const __m512i odd = _mm512_setr_epi32(1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31);
  const __m512i low = _mm512_set1_epi32(0xffff);
  const __m512i b0 = _mm512_min_epu16(_mm512_loadu_si512(bones), last), b1 = _mm512_min_epu16(_mm512_loadu_si512(bones + 32), last);
  const __m512i be = _mm512_permutex2var_epi32(b0, even, b1), bo = _mm512_permutex2var_epi32(b0, odd, b1);
  idx[0] = _mm512_and_si512(be, low), idx[1] = _mm512_srli_epi32(be, 16);
  idx[2] = _mm512_and_si512(bo, low), idx[3] = _mm512_srli_epi32(bo, 16);
  const __m512i w0 = _mm512_loadu_si512(weights), w1 = _mm512_loadu_si512(weights + 32);
  const __m512i we = _mm512_permutex2var_epi32(w0, even, w1), wo = _mm512_permutex2var_epi32(w0, odd, w1);
  u[0] = _mm512_cvtepi32_ps(_mm512_and_si512(we, low)), u[1] = _mm512_cvtepi32_ps(_mm512_srli_epi32(we, 16));
  u[2] = _mm512_cvtepi32_ps(_mm512_and_si512(wo, low)), u[3] = _mm512_cvtepi32_ps(_mm512_srli_epi32(wo, 16));
}

// Rows (x', y', z') of sixteen vertices back to (x y z)·16: output float n is row n % 3 of vertex
// n / 3.
__attribute__((target("avx512f,avx512bw,avx512dq,avx512vl,fma"), always_inline)) inline void interleave16(
    const __m512 row[3], float* out) {
  alignas(64) static constexpr int32_t kFirst[3][16] = {{0, 16, 0, 1, 17, 0, 2, 18, 0, 3, 19, 0, 4, 20, 0, 5},
                                                        {21, 0, 6, 22, 0, 7, 23, 0, 8, 24, 0, 9, 25, 0, 10, 26},
                                                        {0, 11, 27, 0, 12, 28, 0, 13, 29, 0, 14, 30, 0, 15, 31, 0}};
  alignas(64) static constexpr int32_t kSecond[3][16] = {{0, 1, 16, 3, 4, 17, 6, 7, 18, 9, 10, 19, 12, 13, 20, 15},
                                                         {0, 21, 2, 3, 22, 5, 6, 23, 8, 9, 24, 11, 12, 25, 14, 15},
                                                         {26, 1, 2, 27, 4, 5, 28, 7, 8, 29, 10, 11, 30, 13, 14, 31}};
  for (int q = 0; q < 3; ++q) {
    const __m512 xy = _mm512_permutex2var_ps(row[0], _mm512_load_si512(kFirst[q]), row[1]);
    _mm512_storeu_ps(out + 16 * q, _mm512_permutex2var_ps(xy, _mm512_load_si512(kSecond[q]), row[2]));
  }
}

// Sixteen vertices: 48 position floats, 64 bone indices and 64 weights in, 48 floats out.
__attribute__((target("avx512f,avx512bw,avx512dq,avx512vl,fma"), always_inline)) inline void skin16_tables(
    const float* tables, __m512i last, const float* pos, const uint16_t* bones, const uint16_t* weights, float* out) {
  __m512 x, y, z, u[4];
  __m512i idx[4];
  deinterleave16(pos, x, y, z);
  load_skin16(bones, weights, last, idx, u);
  __m512 row[3];
#pragma GCC unroll 3
  for (int r = 0; r < 3; ++r) {
    // Row r of each influence's transform applied to (x, y, z, 1), weighted and summed.
    __m512 m0[4], m1[4], m2[4], m3[4];  // entries (r, 0..3) of each influence
    lookup4(tables + 32 * (4 * r + 2), idx, m2);
    lookup4(tables + 32 * (4 * r + 3), idx, m3);
    __m512 part[4];
    for (int k = 0; k < 4; ++k) part[k] = _mm512_fmadd_ps(m2[k], z, m3[k]);
    lookup4(tables + 32 * (4 * r + 1), idx, m1);
    for (int k = 0; k < 4; ++k) part[k] = _mm512_fmadd_ps(m1[k], y, part[k]);
    lookup4(tables + 32 * (4 * r), idx, m0);
    // Two chains of two influences each: half the latency of one chain of four.
    const __m512 s01 = _mm512_fmadd_ps(u[1], _mm512_fmadd_ps(m0[1], x, part[1]), _mm512_mul_ps(u[0], _mm512_fmadd_ps(m0[0], x, part[0])));
    const __m512 s23 = _mm512_fmadd_ps(u[3], _mm512_fmadd_ps(m0[3], x, part[3]), _mm512_mul_ps(u[2], _mm512_fmadd_ps(m0[2], x, part[2])));
    row[r] = _mm512_add_ps(s01, s23);
  }
  interleave16(row, out);
}

// 33 to 64 bones: the entry tables as 16-bit halves, so that one word permute (vpermt2w, 64
// entries in two registers) looks an entry's high or low halves up for 32 vertices, and two
// unpacks rebuild the floats. Float permutes read only 32 entries, and two of them and a blend per
// 16 vertices measured 5-19% slower.
// Scratch layout: for entry e, 256 bytes at 256 e: the high halves of the 64 bones' values, then
// the low halves.
float* build_word_tables(std::span<const Matrix3x4> palette, std::span<float> scratch) {
  const uintptr_t address = reinterpret_cast<uintptr_t>(scratch.data());
  float* const first = scratch.data() + ((64 - address % 64) % 64) / sizeof(float);
  uint16_t words[12][2][64] = {};
  for (size_t j = 0; j < palette.size(); ++j)
    for (size_t e = 0; e < 12; ++e) {
      uint32_t bits;
      const float f = palette[j].m[e] * (1.0f / 65535.0f);
      std::memcpy(&bits, &f, 4);
      words[e][0][j] = uint16_t(bits >> 16), words[e][1][j] = uint16_t(bits);
    }
  std::memcpy(first, words, sizeof(words));
  return first;
}

// Thirty-two vertices: 96 position floats, 128 bone indices and 128 weights in, 96 floats out.
__attribute__((target("avx512f,avx512bw,avx512dq,avx512vl,fma"), always_inline)) inline void skin32_words(
    const float* tables, __m512i last, const float* pos, const uint16_t* bones, const uint16_t* weights, float* out) {
  __m512 x[2], y[2], z[2], u[2][4];
  __m512i idx[2][4];
  for (int g = 0; g < 2; ++g) {
    deinterleave16(pos + 48 * g, x[g], y[g], z[g]);
    load_skin16(bones + 64 * g, weights + 64 * g, last, idx[g], u[g]);
  }
  // Word lane 8c + r of each 128-bit lane c holds vertex 4c + r of the first sixteen for r < 4,
  // of the second sixteen for r >= 4: the order the unpacks below put the floats back in.
  __m512i word_idx[4];
  for (int k = 0; k < 4; ++k) word_idx[k] = _mm512_packus_epi32(idx[0][k], idx[1][k]);
  __m512 row[2][3];
#pragma GCC unroll 3
  for (int r = 0; r < 3; ++r) {
    __m512 part[2][4];
#pragma GCC unroll 4
    for (int c = 3; c >= 0; --c) {
      const __m512i* t = reinterpret_cast<const __m512i*>(tables) + 4 * (4 * r + c);
      const __m512i h0 = _mm512_load_si512(t), h1 = _mm512_load_si512(t + 1), l0 = _mm512_load_si512(t + 2),
                    l1 = _mm512_load_si512(t + 3);
#pragma GCC unroll 4
      for (int k = 0; k < 4; ++k) {
        const __m512i hi = _mm512_permutex2var_epi16(h0, word_idx[k], h1), lo = _mm512_permutex2var_epi16(l0, word_idx[k], l1);
        const __m512 m[2] = {_mm512_castsi512_ps(_mm512_unpacklo_epi16(lo, hi)), _mm512_castsi512_ps(_mm512_unpackhi_epi16(lo, hi))};
        for (int g = 0; g < 2; ++g)
          part[g][k] = c == 3 ? m[g] : _mm512_fmadd_ps(m[g], c == 2 ? z[g] : c == 1 ? y[g] : x[g], part[g][k]);
      }
    }
    for (int g = 0; g < 2; ++g)
      row[g][r] = _mm512_add_ps(_mm512_fmadd_ps(u[g][1], part[g][1], _mm512_mul_ps(u[g][0], part[g][0])),
                                _mm512_fmadd_ps(u[g][3], part[g][3], _mm512_mul_ps(u[g][2], part[g][2])));
  }
  for (int g = 0; g < 2; ++g) interleave16(row[g], out + 48 * g);
}

// Runs `Block` (kBlock vertices at a time) over [begin, end), prefetching the inputs 128
// vertices ahead (up to prefetch_end, when later); the last 1 to kBlock − 1 vertices go through
// the same block, padded with zero weights.
using TableBlock = void (*)(const float*, __m512i, const float*, const uint16_t*, const uint16_t*, float*);
template <size_t kBlock, TableBlock Block>
__attribute__((target("avx512f,avx512bw,avx512dq,avx512vl,fma"))) void skin_table_blocks(
    const float* tables, uint32_t max_bone, const float* pos, const uint16_t* bones, const uint16_t* weights, float* out,
    size_t begin, size_t end, size_t prefetch_end) {
  constexpr size_t kPrefetchAhead = 128;  // vertices
  const __m512i last = _mm512_set1_epi16(int16_t(uint16_t(max_bone)));
  // Prefetching may run past `end` up to `prefetch_end` (a partition's run ends where the next
  // one starts).
  prefetch_end = std::max(prefetch_end, end);
  size_t i = begin;
  for (; end - i >= kBlock; i += kBlock) {
    if (prefetch_end - i >= kPrefetchAhead + kBlock) {
      const char* p = reinterpret_cast<const char*>(pos + 3 * (i + kPrefetchAhead));
      const char* b = reinterpret_cast<const char*>(bones + 4 * (i + kPrefetchAhead));
      const char* w = reinterpret_cast<const char*>(weights + 4 * (i + kPrefetchAhead));
      for (size_t l = 0; l < 12 * kBlock; l += 64) _mm_prefetch(p + l, _MM_HINT_T0);
      for (size_t l = 0; l < 8 * kBlock; l += 64) _mm_prefetch(b + l, _MM_HINT_T0), _mm_prefetch(w + l, _MM_HINT_T0);
    }
    Block(tables, last, pos + 3 * i, bones + 4 * i, weights + 4 * i, out + 3 * i);
  }
  if (i == end) return;
  const size_t n = end - i;
  alignas(64) float p[3 * kBlock] = {}, o[3 * kBlock];
  alignas(64) uint16_t b[4 * kBlock] = {}, w[4 * kBlock] = {};
  std::copy(pos + 3 * i, pos + 3 * end, p);
  std::copy(bones + 4 * i, bones + 4 * end, b);
  std::copy(weights + 4 * i, weights + 4 * end, w);
  Block(tables, last, p, b, w, o);
  std::copy(o, o + 3 * n, out + 3 * i);
}
// skin_table_blocks prefetching up to `end`: the kernel signature Run() picks from.
template <size_t kBlock, TableBlock Block>
__attribute__((target("avx512f,avx512bw,avx512dq,avx512vl,fma"))) void skin_in_blocks(
    const float* tables, uint32_t max_bone, const float* pos, const uint16_t* bones, const uint16_t* weights, float* out,
    size_t begin, size_t end) {
  skin_table_blocks<kBlock, Block>(tables, max_bone, pos, bones, weights, out, begin, end, end);
}

// A partition's runs [run_begin, run_end): each run's 32-entry tables from the palette (its bones
// only, scaled like build_tables), then the 16-vertex table loop on its local indices; a run that
// needs more than 32 bones goes through the per-vertex-matrix loop on `packed`.
__attribute__((target("avx512f,avx512bw,avx512dq,avx512vl,avx2,fma"))) void skin_runs(
    std::span<const Matrix3x4> palette, const float* packed, uint32_t max_bone, const SkinPartition& partition,
    const float* pos, const uint16_t* weights, float* out, size_t run_begin, size_t run_end) {
  alignas(64) float tables[12 * 32] = {};  // lanes past a run's bones are never indexed
  const uint16_t* local = partition.local_bones.data();
  for (size_t r = run_begin; r < run_end; ++r) {
    const SkinRun& run = partition.runs[r];
    const size_t b = run.first_vertex, e = b + run.vertex_count;
    if (run.bone_count == 0) {
      skin_avx512(packed, max_bone, pos, local, weights, out, b, e);
      continue;
    }
    for (uint32_t l = 0; l < run.bone_count; ++l) {
      const float* m = palette[run.bones[l]].m;
      for (size_t n = 0; n < 12; ++n) tables[32 * n + l] = m[n] * (1.0f / 65535.0f);
    }
    skin_table_blocks<16, skin16_tables>(tables, run.bone_count - 1, pos, local, weights, out, b, e, partition.vertex_count);
  }
}
#pragma GCC diagnostic pop
#endif

}  // namespace

bool FastSkinningJob::Supports(SkinningIsa isa) {
  switch (isa) {
    case SkinningIsa::kBest:
    case SkinningIsa::kScalar:
      return true;
#ifdef OSSIFY_X86
    case SkinningIsa::kAvx2Fma:
      return has_avx2_fma();
    case SkinningIsa::kAvx512:
      return has_avx512();
#else
    default:
      return false;
#endif
  }
  return false;
}

SkinningIsa FastSkinningJob::Resolve(SkinningIsa isa) {
  if (isa != SkinningIsa::kBest) return isa;
  if (Supports(SkinningIsa::kAvx512)) return SkinningIsa::kAvx512;
  if (Supports(SkinningIsa::kAvx2Fma)) return SkinningIsa::kAvx2Fma;
  return SkinningIsa::kScalar;
}

const char* FastSkinningJob::IsaName(SkinningIsa isa) {
  switch (Resolve(isa)) {
    case SkinningIsa::kAvx512:
      return "avx512";
    case SkinningIsa::kAvx2Fma:
      return "avx2+fma";
    default:
      return "scalar";
  }
}

const char* FastSkinningJob::Isa() { return IsaName(SkinningIsa::kBest); }

bool FastSkinningJob::Validate() const {
  const size_t V = rest_positions.size() / 3;
  if (partition && (partition->vertex_count != V || partition->palette_size != palette.size() ||
                    partition->local_bones.size() != 4 * V))
    return false;
  return !palette.empty() && rest_positions.size() == 3 * V && out_positions.size() == 3 * V && bones.size() == 4 * V &&
         weights.size() == 4 * V && scratch.size() >= fast_skinning_scratch_floats(palette.size()) && Supports(isa);
}

bool FastSkinningJob::UsesPartition() const {
  return partition && Resolve(isa) == SkinningIsa::kAvx512 && palette.size() > 32 && mean_run_vertices(*partition) >= 64;
}

const char* FastSkinningJob::KernelName(SkinningIsa isa, size_t bone_count, bool partitioned) {
  switch (Resolve(isa)) {
    case SkinningIsa::kAvx512:
      if (partitioned && bone_count > 32) return "avx512, 32-bone tables per run";
      return bone_count <= 32 ? "avx512, 32-bone tables" : bone_count <= kMaxTableBones ? "avx512, 64-bone word tables" : "avx512, matrix per vertex";
    case SkinningIsa::kAvx2Fma:
      return "avx2+fma";
    default:
      return "scalar";
  }
}

bool FastSkinningJob::Run() const {
  if (!Validate()) return false;
  const size_t V = rest_positions.size() / 3, J = palette.size();
  const uint32_t max_bone = uint32_t(J - 1);
#ifdef OSSIFY_X86
  if (UsesPartition()) {
    const float* matrices = repack_palette(palette, scratch);  // for runs of more than 32 bones
    auto runs = [&](size_t b, size_t e) {
      skin_runs(palette, matrices, max_bone, *partition, rest_positions.data(), weights.data(), out_positions.data(), b, e);
    };
    if (pool && pool->threads() > 1 && V >= 4096)
      pool->run(partition->runs.size(), runs);
    else
      runs(0, partition->runs.size());
    return true;
  }
#endif
  auto kernel = skin_scalar;
  const float* packed = nullptr;
#ifdef OSSIFY_X86
  switch (Resolve(isa)) {
    case SkinningIsa::kAvx512:
      if (J <= 32) {
        kernel = skin_in_blocks<16, skin16_tables>, packed = build_tables(palette, scratch);
      } else if (J <= kMaxTableBones) {
        kernel = skin_in_blocks<32, skin32_words>, packed = build_word_tables(palette, scratch);
      } else {
        kernel = skin_avx512;
      }
      break;
    case SkinningIsa::kAvx2Fma:
      kernel = skin_avx2;
      break;
    default:
      break;
  }
#endif
  if (!packed) packed = repack_palette(palette, scratch);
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
