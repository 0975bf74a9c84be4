// H = P Q for the weight solver's per-vertex dot products (private to the encoder).
#pragma once

#include <cstddef>

namespace ossify::encoder::detail {

// Columns of Q and H are padded to a multiple of this.
inline constexpr size_t kRowProductPad = 8;

// H (rows x cols) = P (rows x depth) Q (depth x cols), all row-major and dense; cols must be a
// multiple of kRowProductPad. Uses AVX-512 or AVX2/FMA where the CPU has them (checked at run
// time; the two give the same bits), else a portable loop, which may differ in the last bits,
// never in what it computes.
void row_product(const double* P, size_t rows, size_t depth, const double* Q, size_t cols, double* H);

}  // namespace ossify::encoder::detail
