// The baseline a user would otherwise ship (docs/DESIGN.md §5): every frame's positions quantized
// over the bounding box of all frames (one scale, the largest extent) and compressed with
// meshoptimizer's vertex codec, frame by frame or as deltas from the previous frame; the
// triangles once through the index codec; also with the rig file's entropy stage after it. Every
// report of Ossify's sizes sits beside this one.
#pragma once

#include <cstddef>

#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/result.h"

namespace ossify {

struct BaselineReport {
  int bits = 16;                    // per coordinate
  size_t triangle_bytes = 0;        // index codec, vertex-cache order
  size_t frame_by_frame_bytes = 0;  // triangles + every frame encoded on its own
  size_t delta_bytes = 0;           // triangles + frame 0 + zigzag deltas from the previous frame
  size_t bytes = 0;                 // the smaller of the two: what the user would ship
  double ratio = 0;                 // raw_bytes (DESIGN.md §4) / bytes
  double erms = 0;                  // of the dequantized positions, every frame
  // The same streams through the rig file's entropy stage (one zstd frame over each layout's
  // frames and one over the triangles), the smaller layout: the fair comparison for files of
  // version 6 on.
  size_t entropy_stage_bytes = 0;
  double entropy_stage_ratio = 0;
};

// Measures the baseline on `animation` at `bits` (1..16) per coordinate. Fails on an empty
// animation or bits out of range.
Result<BaselineReport> vertex_animation_baseline(const MeshAnimation& animation, int bits = 16);

}  // namespace ossify
