#include "ossify/runtime/skinning_job.h"

namespace ossify::runtime {

bool SkinningJob::Validate() const {
  const size_t V = rest_positions.size() / 3;
  if (rest_positions.size() != 3 * V || out_positions.size() != 3 * V || bones.size() != 4 * V || weights.size() != 4 * V)
    return false;
  for (size_t n = 0; n < bones.size(); ++n)
    if (weights[n] != 0 && bones[n] >= palette.size()) return false;
  return true;
}

bool SkinningJob::Run() const {
  if (!Validate()) return false;
  const size_t V = rest_positions.size() / 3;
  for (size_t i = 0; i < V; ++i) {
    const float* p = &rest_positions[3 * i];
    float o[3] = {0, 0, 0};
    for (int s = 0; s < 4; ++s) {
      const float w = weights[4 * i + size_t(s)];
      if (w == 0) continue;
      const float* m = palette[bones[4 * i + size_t(s)]].m;
      for (int r = 0; r < 3; ++r) o[r] += w * (m[4 * r] * p[0] + m[4 * r + 1] * p[1] + m[4 * r + 2] * p[2] + m[4 * r + 3]);
    }
    for (int r = 0; r < 3; ++r) out_positions[3 * i + size_t(r)] = o[r];
  }
  return true;
}

}  // namespace ossify::runtime
