#include "ossify/runtime/animation_jobs.h"

#include <algorithm>
#include <charconv>
#include <cmath>

#include "ossify/formats/rig_pose.h"

namespace ossify::runtime {

ClipTracks ClipLibrary::clip_tracks(const Rig& rig, const Clip& c) {
  const size_t J = rig.bone_count();
  ClipTracks t;
  t.name = c.name, t.fps = c.fps, t.frame_count = c.frame_count;
  t.rotations.resize(4 * c.frame_count * J);
  t.translations.resize(3 * c.frame_count * J);
  for (size_t k = 0; k < c.frame_count; ++k) {
    const size_t g = c.first_frame + k;
    global_to_local<float>(rig.parents, rig.joints, std::span(&rig.rotations[4 * g * J], 4 * J),
                           std::span(&rig.translations[3 * g * J], 3 * J), std::span(&t.rotations[4 * k * J], 4 * J),
                           std::span(&t.translations[3 * k * J], 3 * J));
  }
  return t;
}

ClipLibrary::ClipLibrary(const Rig& rig) : bones_(rig.bone_count()) {
  for (const Clip& c : rig.clip_list()) clips_.push_back(clip_tracks(rig, c));
}

const ClipTracks* ClipLibrary::find(std::string_view which) const {
  for (const ClipTracks& c : clips_)
    if (c.name == which) return &c;
  size_t index = 0;
  const char* end = which.data() + which.size();
  auto [p, ec] = std::from_chars(which.data(), end, index);
  if (ec == std::errc() && p == end && !which.empty() && index < clips_.size()) return &clips_[index];
  return nullptr;
}

bool SamplingJob::Validate() const {
  if (!clip || clip->frame_count == 0 || !(clip->fps > 0)) return false;
  const size_t J = rotations.size() / 4;
  return rotations.size() == 4 * J && translations.size() == 3 * J && clip->rotations.size() == 4 * clip->frame_count * J &&
         clip->translations.size() == 3 * clip->frame_count * J;
}

bool SamplingJob::Run() const {
  if (!Validate()) return false;
  const size_t J = rotations.size() / 4, F = clip->frame_count;
  double f = std::isfinite(seconds) ? seconds * clip->fps : 0.0;
  if (mode == PlaybackMode::kLoop && F > 1) {
    f = std::fmod(f, double(F - 1));
    if (f < 0) f += double(F - 1);
  }
  f = std::clamp(f, 0.0, double(F - 1));
  const size_t k0 = std::min(size_t(f), F - 1), k1 = std::min(k0 + 1, F - 1);
  const float u = float(f - double(k0));
  const float* ra = &clip->rotations[4 * k0 * J];
  const float* rb = &clip->rotations[4 * k1 * J];
  const float* ta = &clip->translations[3 * k0 * J];
  const float* tb = &clip->translations[3 * k1 * J];
  for (size_t j = 0; j < J; ++j) {
    const float* a = ra + 4 * j;
    const float* b = rb + 4 * j;
    const float sign = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] < 0 ? -1.0f : 1.0f;  // shortest arc
    float q[4], n = 0;
    for (int c = 0; c < 4; ++c) q[c] = a[c] * (1 - u) + sign * b[c] * u, n += q[c] * q[c];
    const float inv = 1.0f / std::sqrt(n);
    for (int c = 0; c < 4; ++c) rotations[4 * j + size_t(c)] = q[c] * inv;
    for (int c = 0; c < 3; ++c) translations[3 * j + size_t(c)] = ta[3 * j + size_t(c)] * (1 - u) + tb[3 * j + size_t(c)] * u;
  }
  return true;
}

bool BlendingJob::Validate() const {
  if (layers.empty()) return false;
  const size_t J = rotations.size() / 4;
  if (rotations.size() != 4 * J || translations.size() != 3 * J) return false;
  float sum = 0;
  for (const BlendLayer& l : layers) {
    if (l.rotations.size() != 4 * J || l.translations.size() != 3 * J) return false;
    if (!(std::isfinite(l.weight) && l.weight >= 0)) return false;
    sum += l.weight;
  }
  return sum > 0 && std::isfinite(sum);
}

bool BlendingJob::Run() const {
  if (!Validate()) return false;
  const size_t J = rotations.size() / 4;
  float total = 0;
  for (const BlendLayer& l : layers) total += l.weight;
  const float inv_total = 1.0f / total;
  for (size_t j = 0; j < J; ++j) {
    const float* first = &layers[0].rotations[4 * j];
    float q[4] = {0, 0, 0, 0}, t[3] = {0, 0, 0};
    for (const BlendLayer& l : layers) {
      const float* r = &l.rotations[4 * j];
      const float side = r[0] * first[0] + r[1] * first[1] + r[2] * first[2] + r[3] * first[3] < 0 ? -l.weight : l.weight;
      for (int c = 0; c < 4; ++c) q[c] += side * r[c];
      for (int c = 0; c < 3; ++c) t[c] += l.weight * l.translations[3 * j + size_t(c)];
    }
    const float n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    // Opposite rotations of equal weight cancel; the first layer's stands in for their mean.
    if (!(n > 1e-12f)) {
      for (int c = 0; c < 4; ++c) q[c] = first[c];
    } else {
      for (int c = 0; c < 4; ++c) q[c] /= n;
    }
    for (int c = 0; c < 4; ++c) rotations[4 * j + size_t(c)] = q[c];
    for (int c = 0; c < 3; ++c) translations[3 * j + size_t(c)] = t[c] * inv_total;
  }
  return true;
}

bool LocalToModelJob::Validate() const {
  const size_t J = parents.size();
  if (joints.size() != 3 * J || rotations.size() != 4 * J || translations.size() != 3 * J || model_rotations.size() != 4 * J ||
      model_translations.size() != 3 * J || !(palette.empty() || palette.size() == J))
    return false;
  for (size_t j = 0; j < J; ++j)
    if (parents[j] < -1 || parents[j] >= int32_t(j)) return false;
  return true;
}

bool LocalToModelJob::Run() const {
  if (!Validate()) return false;
  for (size_t j = 0; j < parents.size(); ++j) {
    local_to_global_bone<float>(j, parents, joints, rotations, translations, model_rotations, model_translations);
    if (!palette.empty()) palette[j] = palette_matrix(&model_rotations[4 * j], &model_translations[3 * j]);
  }
  return true;
}

}  // namespace ossify::runtime
