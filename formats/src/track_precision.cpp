#include "ossify/formats/track_precision.h"

#include <algorithm>
#include <cmath>

namespace ossify {

namespace {

// How much coarser than the file's settings one bone may be stored: at most 64 times (a bone that
// carries nothing, whose error no vertex shows, stays close enough that sampling between frames and
// blending, which interpolate its local transform and its children's separately, stay near the
// keyed frames' accuracy).
constexpr int kMaxCoarser = 6;

}  // namespace

TrackPrecision track_precision(const Rig& rig, int rotation_bits, double translation_step, double min_unit, bool per_bone) {
  const size_t J = rig.bone_count(), V = rig.vertex_count();
  const int b = std::clamp(rotation_bits, 4, 16);
  TrackPrecision p;
  p.rotation_bits.assign(J, b);
  p.translation_shift.assign(J, 0);
  p.translation_unit = std::max(translation_step, min_unit);
  if (!per_bone || J == 0) return p;
  // A_j and W_j (track_precision.h), in double, vertices in index order.
  std::vector<double> lever(J, 0.0), mass(J, 0.0);
  for (size_t i = 0; i < V; ++i)
    for (size_t s = 0; s < 4; ++s) {
      const double w = rig.skin_weights[4 * i + s];
      const size_t j = rig.skin_bones[4 * i + s];
      if (!(w > 0) || j >= J) continue;
      double r2 = 0;
      for (size_t c = 0; c < 3; ++c) {
        const double d = double(rig.rest_positions[3 * i + c]) - double(rig.joints[3 * j + c]);
        r2 += d * d;
      }
      lever[j] += w * w * r2;
      mass[j] += w * w;
    }
  double lever_mean = 0, mass_mean = 0;
  size_t carried = 0;
  for (size_t j = 0; j < J; ++j)
    if (mass[j] > 0) lever_mean += lever[j], mass_mean += mass[j], ++carried;
  if (carried == 0) return p;
  lever_mean /= double(carried), mass_mean /= double(carried);
  for (size_t j = 0; j < J; ++j) {
    int fewer = kMaxCoarser, shift = kMaxCoarser;  // a bone that carries nothing
    if (lever[j] > 0) fewer = int(std::lround(0.5 * std::log2(lever_mean / lever[j])));
    if (mass[j] > 0) shift = int(std::lround(0.5 * std::log2(mass_mean / mass[j])));
    p.rotation_bits[j] = std::max(b - std::clamp(fewer, 0, kMaxCoarser), std::min(b, 4));
    p.translation_shift[j] = std::clamp(shift, 0, kMaxCoarser);
  }
  // Each bone's step as a multiple of the unit, where that is coarser than the unit itself (the
  // int32 floor can make the unit coarser than the file's step).
  for (size_t j = 0; j < J; ++j) {
    const double step = std::ldexp(translation_step, p.translation_shift[j]);
    p.translation_shift[j] = step > p.translation_unit ? int(std::lround(std::log2(step / p.translation_unit))) : 0;
  }
  return p;
}

}  // namespace ossify
