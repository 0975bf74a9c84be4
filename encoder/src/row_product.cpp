#include "row_product.h"

#include <Eigen/Core>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define OSSIFY_ROW_PRODUCT_X86 1
#endif

namespace ossify::encoder::detail {

namespace {

using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

void row_product_portable(const double* P, size_t rows, size_t depth, const double* Q, size_t cols, double* H) {
  Eigen::Map<RowMajor>(H, Eigen::Index(rows), Eigen::Index(cols)).noalias() =
      Eigen::Map<const RowMajor>(P, Eigen::Index(rows), Eigen::Index(depth)) *
      Eigen::Map<const RowMajor>(Q, Eigen::Index(depth), Eigen::Index(cols));
}

#ifdef OSSIFY_ROW_PRODUCT_X86
// Four rows of P against eight columns of Q at a time: per depth step 4 broadcasts, 2 loads and
// 8 FMAs, so the loop is bound by the FMA ports rather than by loads.
__attribute__((target("avx2,fma"))) void row_product_avx2(const double* P, size_t rows, size_t depth, const double* Q,
                                                           size_t cols, double* H) {
  size_t r = 0;
  for (; r + 4 <= rows; r += 4) {
    const double* p0 = P + r * depth;
    const double* p1 = p0 + depth;
    const double* p2 = p1 + depth;
    const double* p3 = p2 + depth;
    for (size_t c = 0; c < cols; c += 8) {
      __m256d a0 = _mm256_setzero_pd(), b0 = a0, a1 = a0, b1 = a0, a2 = a0, b2 = a0, a3 = a0, b3 = a0;
      for (size_t d = 0; d < depth; ++d) {
        const __m256d q0 = _mm256_loadu_pd(Q + d * cols + c), q1 = _mm256_loadu_pd(Q + d * cols + c + 4);
        __m256d x = _mm256_broadcast_sd(p0 + d);
        a0 = _mm256_fmadd_pd(x, q0, a0), b0 = _mm256_fmadd_pd(x, q1, b0);
        x = _mm256_broadcast_sd(p1 + d);
        a1 = _mm256_fmadd_pd(x, q0, a1), b1 = _mm256_fmadd_pd(x, q1, b1);
        x = _mm256_broadcast_sd(p2 + d);
        a2 = _mm256_fmadd_pd(x, q0, a2), b2 = _mm256_fmadd_pd(x, q1, b2);
        x = _mm256_broadcast_sd(p3 + d);
        a3 = _mm256_fmadd_pd(x, q0, a3), b3 = _mm256_fmadd_pd(x, q1, b3);
      }
      double* h = H + r * cols + c;
      _mm256_storeu_pd(h, a0), _mm256_storeu_pd(h + 4, b0);
      _mm256_storeu_pd(h + cols, a1), _mm256_storeu_pd(h + cols + 4, b1);
      _mm256_storeu_pd(h + 2 * cols, a2), _mm256_storeu_pd(h + 2 * cols + 4, b2);
      _mm256_storeu_pd(h + 3 * cols, a3), _mm256_storeu_pd(h + 3 * cols + 4, b3);
    }
  }
  for (; r < rows; ++r) {
    const double* p = P + r * depth;
    for (size_t c = 0; c < cols; c += 8) {
      __m256d a = _mm256_setzero_pd(), b = a;
      for (size_t d = 0; d < depth; ++d) {
        const __m256d x = _mm256_broadcast_sd(p + d);
        a = _mm256_fmadd_pd(x, _mm256_loadu_pd(Q + d * cols + c), a);
        b = _mm256_fmadd_pd(x, _mm256_loadu_pd(Q + d * cols + c + 4), b);
      }
      _mm256_storeu_pd(H + r * cols + c, a), _mm256_storeu_pd(H + r * cols + c + 4, b);
    }
  }
}

// The same blocking with 512-bit registers: four rows against sixteen columns (eight where only
// eight are left). Each lane still accumulates its dot product in depth order with FMAs, so the
// result is bit for bit the AVX2 one, and the rig does not depend on the CPU.
// GCC 12's AVX-512 headers trip -Wmaybe-uninitialized on their own _mm512_undefined_*() (GCC bug
// 105593).
#pragma GCC diagnostic push
#if !defined(__clang__)  // clang has no such warning (and warns about the unknown name)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
__attribute__((target("avx512f,avx2,fma"))) void row_product_avx512(const double* P, size_t rows, size_t depth,
                                                                     const double* Q, size_t cols, double* H) {
  size_t r = 0;
  for (; r + 4 <= rows; r += 4) {
    const double* p0 = P + r * depth;
    const double* p1 = p0 + depth;
    const double* p2 = p1 + depth;
    const double* p3 = p2 + depth;
    size_t c = 0;
    for (; c + 16 <= cols; c += 16) {
      __m512d a0 = _mm512_setzero_pd(), b0 = a0, a1 = a0, b1 = a0, a2 = a0, b2 = a0, a3 = a0, b3 = a0;
      for (size_t d = 0; d < depth; ++d) {
        const __m512d q0 = _mm512_loadu_pd(Q + d * cols + c), q1 = _mm512_loadu_pd(Q + d * cols + c + 8);
        __m512d x = _mm512_set1_pd(p0[d]);
        a0 = _mm512_fmadd_pd(x, q0, a0), b0 = _mm512_fmadd_pd(x, q1, b0);
        x = _mm512_set1_pd(p1[d]);
        a1 = _mm512_fmadd_pd(x, q0, a1), b1 = _mm512_fmadd_pd(x, q1, b1);
        x = _mm512_set1_pd(p2[d]);
        a2 = _mm512_fmadd_pd(x, q0, a2), b2 = _mm512_fmadd_pd(x, q1, b2);
        x = _mm512_set1_pd(p3[d]);
        a3 = _mm512_fmadd_pd(x, q0, a3), b3 = _mm512_fmadd_pd(x, q1, b3);
      }
      double* h = H + r * cols + c;
      _mm512_storeu_pd(h, a0), _mm512_storeu_pd(h + 8, b0);
      _mm512_storeu_pd(h + cols, a1), _mm512_storeu_pd(h + cols + 8, b1);
      _mm512_storeu_pd(h + 2 * cols, a2), _mm512_storeu_pd(h + 2 * cols + 8, b2);
      _mm512_storeu_pd(h + 3 * cols, a3), _mm512_storeu_pd(h + 3 * cols + 8, b3);
    }
    for (; c < cols; c += 8) {
      __m512d a0 = _mm512_setzero_pd(), a1 = a0, a2 = a0, a3 = a0;
      for (size_t d = 0; d < depth; ++d) {
        const __m512d q = _mm512_loadu_pd(Q + d * cols + c);
        a0 = _mm512_fmadd_pd(_mm512_set1_pd(p0[d]), q, a0);
        a1 = _mm512_fmadd_pd(_mm512_set1_pd(p1[d]), q, a1);
        a2 = _mm512_fmadd_pd(_mm512_set1_pd(p2[d]), q, a2);
        a3 = _mm512_fmadd_pd(_mm512_set1_pd(p3[d]), q, a3);
      }
      double* h = H + r * cols + c;
      _mm512_storeu_pd(h, a0), _mm512_storeu_pd(h + cols, a1), _mm512_storeu_pd(h + 2 * cols, a2), _mm512_storeu_pd(h + 3 * cols, a3);
    }
  }
  if (r < rows) row_product_avx2(P + r * depth, rows - r, depth, Q, cols, H + r * cols);
}
#pragma GCC diagnostic pop

bool has_avx2_fma() {
  static const bool yes = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return yes;
}

bool has_avx512() {
  static const bool yes = has_avx2_fma() && __builtin_cpu_supports("avx512f");
  return yes;
}
#endif

}  // namespace

void row_product(const double* P, size_t rows, size_t depth, const double* Q, size_t cols, double* H) {
#ifdef OSSIFY_ROW_PRODUCT_X86
  if (has_avx512()) return row_product_avx512(P, rows, depth, Q, cols, H);
  if (has_avx2_fma()) return row_product_avx2(P, rows, depth, Q, cols, H);
#endif
  row_product_portable(P, rows, depth, Q, cols, H);
}

}  // namespace ossify::encoder::detail
