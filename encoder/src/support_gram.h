// The normal equations of one vertex on the bones it carries, as the support refit builds them
// (private to the encoder, exposed for its tests).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "ossify/encoder/rigid_record.h"
#include "ossify/formats/mesh_animation.h"

namespace ossify::encoder::detail {

// The transforms laid out for support_gram: R (F x J x 9, row-major rotations) and, where the
// CPU has AVX2, M (J x 12 x F: entry e of bone j in frame k at (12 j + e) F + k, the 9 rotation
// entries then the translation), so that four frames of one entry are one load.
struct SupportFrames {
  size_t J = 0, F = 0;
  std::vector<double> R, M;
};
SupportFrames support_frames(const std::vector<RigidTransform>& transforms, size_t bone_count, size_t frame_count);

// For vertex i and its n <= 4 bones: G[4x + z] (x <= z < n) = Σ_k y_xk · y_zk and
// h[x] = Σ_k y_xk · v_ik, y_sk = R_{bone s, k} v_i + t_{bone s, k}, summed over the frames in
// order. Four frames per register where `frames` has M, every sum still added in frame order with
// the scalar loop's operations (no fused multiply-add), so the result is the same double either way.
void support_gram(const MeshAnimation& animation, const SupportFrames& frames, const std::vector<RigidTransform>& transforms,
                  size_t i, const uint16_t* bones, int n, double G[16], double h[4]);

}  // namespace ossify::encoder::detail
