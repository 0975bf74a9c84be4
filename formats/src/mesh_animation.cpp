#include "ossify/formats/mesh_animation.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace ossify {

void bounding_box(std::span<const float> positions, double lo[3], double hi[3]) {
  for (int c = 0; c < 3; ++c) {
    lo[c] = std::numeric_limits<double>::infinity();
    hi[c] = -lo[c];
  }
  for (size_t i = 0; i + 2 < positions.size(); i += 3)
    for (int c = 0; c < 3; ++c) {
      lo[c] = std::min(lo[c], double(positions[i + c]));
      hi[c] = std::max(hi[c], double(positions[i + c]));
    }
}

double bounding_box_diagonal(std::span<const float> positions) {
  if (positions.size() < 3) return 0.0;
  double lo[3], hi[3];
  bounding_box(positions, lo, hi);
  double d2 = 0;
  for (int c = 0; c < 3; ++c) d2 += (hi[c] - lo[c]) * (hi[c] - lo[c]);
  return std::sqrt(d2);
}

}  // namespace ossify
