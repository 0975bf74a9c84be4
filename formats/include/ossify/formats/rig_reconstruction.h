// The rig's reconstruction of its input, straight from the stored quaternions: the scalar
// reference that the encoder's metrics, `ossify eval --cpu` and the tests share.
// Index letters: i vertex, j bone, k frame.
#pragma once

#include <cstddef>
#include <optional>
#include <span>

#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/metrics.h"
#include "ossify/formats/result.h"
#include "ossify/formats/rig.h"

namespace ossify {

// Linear-blend skinning of frame k: out_i = Σ_s w_is (R_jk rest_i + t_jk). `out` holds V x 3
// floats; k < rig.frame_count(). Accumulates in float, in slot order.
void reconstruct_frame(const Rig& rig, size_t k, std::span<float> out);

// The metrics of DESIGN.md §4 of `rig` against every frame of `animation`, with d the diagonal of
// the rig's rest mesh. Fails, naming both counts, when the vertex or frame counts differ.
Result<ErrorMetrics> rig_error(const Rig& rig, const MeshAnimation& animation);

// rig_error when its erms is at most `limit` (any erms when `limit` < 0); nothing, exactly when it
// is above. The frames are reconstructed on `threads` threads (0: every core) and added in order,
// and it returns as soon as the frames so far prove the erms above `limit`
// (ErrorAccumulator::erms_lower_bound). The metrics it returns are rig_error's, bit for bit, at
// any thread count. Same errors as rig_error.
Result<std::optional<ErrorMetrics>> rig_error_within(const Rig& rig, const MeshAnimation& animation, double limit,
                                                     int threads = 1);

// rig_error over each clip of the rig's clip table (clip_list()) on its own: one entry per clip,
// each over that clip's frames only. `first_clip` (optional) takes the animation's frame 0 as
// the rig's frame at that clip's start: for measuring the clips an animation holds against the
// last ones of a rig (add-clip), the animation then covering clips first_clip and on.
// The frames are reconstructed on `threads` threads (0: every core), the figures the same at any
// count.
Result<std::vector<ErrorMetrics>> clip_errors(const Rig& rig, const MeshAnimation& animation, size_t first_clip = 0,
                                              int threads = 1);

}  // namespace ossify
