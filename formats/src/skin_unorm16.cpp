#include "ossify/formats/skin_unorm16.h"

#include <algorithm>
#include <array>
#include <cmath>

namespace ossify {

void weights_to_unorm16(std::span<const float> weights, std::span<uint16_t> out) {
  const size_t V = std::min(weights.size(), out.size()) / 4;
  for (size_t i = 0; i < V; ++i) {
    double sum = 0;
    for (int s = 0; s < 4; ++s) sum += std::max(0.0f, weights[4 * i + size_t(s)]);
    std::array<uint32_t, 4> q{};
    std::array<double, 4> frac{};
    uint32_t total = 0;
    for (int s = 0; s < 4; ++s) {
      const double x = sum > 0 ? std::max(0.0f, weights[4 * i + size_t(s)]) / sum * 65535.0 : (s == 0 ? 65535.0 : 0.0);
      q[size_t(s)] = uint32_t(std::floor(x));
      frac[size_t(s)] = x - std::floor(x);
      total += q[size_t(s)];
    }
    while (total < 65535) {  // at most 3 rounds: hand the remainder to the largest fractions
      const size_t s = size_t(std::max_element(frac.begin(), frac.end()) - frac.begin());
      ++q[s], ++total, frac[s] = -1;
    }
    for (int s = 0; s < 4; ++s) out[4 * i + size_t(s)] = uint16_t(q[size_t(s)]);
  }
}

}  // namespace ossify
