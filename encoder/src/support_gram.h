// The normal equations of one vertex on the bones it carries, as the support refit builds them
// (private to the encoder, exposed for its tests).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "frame_lanes.h"
#include "ossify/encoder/rigid_record.h"
#include "ossify/formats/mesh_animation.h"

namespace ossify::encoder::detail {

// For vertex i and its n <= 4 bones: G[4x + z] (x <= z < n) = Σ_k y_xk · y_zk and
// h[x] = Σ_k y_xk · v_ik, y_sk = R_{bone s, k} v_i + t_{bone s, k}, summed over the frames in
// order. Four frames per register where `frames` has M, every sum still added in frame order with
// the scalar loop's operations (no fused multiply-add), so the result is the same double either way.
void support_gram(const MeshAnimation& animation, const FrameTransforms& frames, const std::vector<RigidTransform>& transforms,
                  size_t i, const uint16_t* bones, int n, double G[16], double h[4]);

}  // namespace ossify::encoder::detail
