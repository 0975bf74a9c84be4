// Skin weights as unorm16: the form the GPU, the CPU fast path and the glTF export use. Shared so
// that every consumer sees the very same integers.
#pragma once

#include <cstdint>
#include <span>

namespace ossify {

// Converts convex float weights (V x 4) to unorm16 that sum to exactly 65535 per vertex (largest
// remainder rounding; a vertex with no positive weight gets 65535 in slot 0). Negative weights
// count as 0. Converts min(weights.size(), out.size()) / 4 vertices.
void weights_to_unorm16(std::span<const float> weights, std::span<uint16_t> out);

}  // namespace ossify
