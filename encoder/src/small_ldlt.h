// The weight solver's small symmetric systems, solved as Eigen's LDLT solves them (private to
// the encoder).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <utility>

namespace ossify::encoder::detail {

// Solves K y = b for m <= 3 unknowns with the operations, in the order and with the branches of
// Eigen 3.4's LDLT (diagonal pivoting, unit-lower L, the pseudo-inverse of D, the triangular
// solves' column and row sweeps), so its results are Eigen's bit for bit: each sum here has at
// most two terms, where any association gives the same rounding. Eigen's general, dynamic-size
// code cost more than the arithmetic on the systems of 1 to 3 unknowns that almost every vertex
// solves (the refinement of horse-gallop at 30 bones took 0.83 s with it, 0.79 s with this).
// `k` holds the lower triangle, k[r][c] for r >= c (the rest is not read), and is overwritten by
// the factors; b and y hold m values and may not overlap.
inline void ldlt_solve_upto3(double k[3][3], const double* b, size_t m, double* y) {
  size_t t[3] = {0, 1, 2};
  if (m > 1) {
    for (size_t c = 0; c < m; ++c) {
      size_t big = c;
      double most = std::fabs(k[c][c]);
      for (size_t r = c + 1; r < m; ++r)
        if (std::fabs(k[r][r]) > most) most = std::fabs(k[r][r]), big = r;
      t[c] = big;
      if (big != c) {
        for (size_t x = 0; x < c; ++x) std::swap(k[c][x], k[big][x]);
        for (size_t r = big + 1; r < m; ++r) std::swap(k[r][c], k[r][big]);
        std::swap(k[c][c], k[big][big]);
        for (size_t r = c + 1; r < big; ++r) std::swap(k[r][c], k[big][r]);
      }
      if (c > 0) {
        double temp[2];
        for (size_t x = 0; x < c; ++x) temp[x] = k[x][x] * k[c][x];
        k[c][c] -= c == 1 ? k[c][0] * temp[0] : k[c][0] * temp[0] + k[c][1] * temp[1];
        for (size_t r = c + 1; r < m; ++r) k[r][c] -= k[r][0] * temp[0];  // c == 1 here
      }
      const double d = k[c][c];
      const bool valid = std::fabs(d) > 0;
      if (c == 0 && !valid) {  // a zero diagonal: Eigen's solve gives zero
        std::fill(y, y + m, 0.0);
        return;
      }
      if (valid)
        for (size_t r = c + 1; r < m; ++r) k[r][c] /= d;
    }
  }
  for (size_t x = 0; x < m; ++x) y[x] = b[x];
  for (size_t x = 0; x < m; ++x)
    if (t[x] != x) std::swap(y[x], y[t[x]]);
  for (size_t c = 0; c < m; ++c)
    if (y[c] != 0)
      for (size_t r = c + 1; r < m; ++r) y[r] -= y[c] * k[r][c];
  for (size_t x = 0; x < m; ++x) y[x] = std::fabs(k[x][x]) > std::numeric_limits<double>::min() ? y[x] / k[x][x] : 0.0;
  for (size_t i = m; i-- > 0;) {
    const size_t rest = m - 1 - i;
    if (rest == 1) y[i] -= k[i + 1][i] * y[i + 1];
    else if (rest == 2) y[i] -= k[i + 1][i] * y[i + 1] + k[i + 2][i] * y[i + 2];
  }
  for (size_t x = m; x-- > 0;)
    if (t[x] != x) std::swap(y[x], y[t[x]]);
}

}  // namespace ossify::encoder::detail
