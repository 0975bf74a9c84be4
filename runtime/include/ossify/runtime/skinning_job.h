// CPU linear-blend skinning, in the style of ozz-animation's SkinningJob: a plain struct of
// caller-owned spans, checked by Validate() and executed by Run(). Run() allocates nothing.
// Index letters: i vertex, j bone.
#pragma once

#include <cstdint>
#include <span>

namespace ossify::runtime {

// A bone's rest -> pose transform as a row-major 3x4 matrix [R | t]: p' = R p + t.
struct Matrix3x4 {
  float m[12];
};

struct SkinningJob {
  std::span<const Matrix3x4> palette;      // J
  std::span<const float> rest_positions;   // V x 3
  std::span<const uint16_t> bones;         // V x 4, indices into palette
  std::span<const float> weights;          // V x 4, >= 0, summing to 1 per vertex
  std::span<float> out_positions;          // V x 3, written

  // True when the spans have consistent sizes and every bone index of a non-zero weight is in
  // the palette. Run() does nothing when this is false.
  bool Validate() const;

  // The scalar reference: v'_i = Σ_s w_is (R_j v_i + t_j). Returns Validate().
  bool Run() const;
};

}  // namespace ossify::runtime
