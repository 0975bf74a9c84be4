// How finely the rig file stores each bone's local track (the writer, and `add-clip` for the clips
// it appends). Index letters: i vertex, j bone.
//
// Each bone's local transform is stored relative to its parent's *decoded* one, so a bone's
// quantization error moves only the vertices it carries, by about w_ij·(δθ_j·|p_i − q_j| + δt_j).
// Its share of the squared error is then about 4^(−b_j)·A_j for b_j rotation bits, with
// A_j = Σ_i w_ij²·|p_i − q_j|² (rest positions p_i, rest joint q_j), and s_j²·W_j for a
// translation step s_j, with W_j = Σ_i w_ij². A uniform setting is sized by the bones with long
// lever arms over many vertices (a spine, the hips) and spends those bits on every small one
// (toes, ears, a tail tip) too. Here a bone whose A_j is at or above the mean over the carried
// bones keeps the file's `rotation_bits` b, and every halving of √A_j below it takes one bit
// off; likewise each halving of √W_j below its mean doubles the bone's translation step, so
// that the small bones' shares rise to the mean one's and no further (as ACL sizes each track by
// its error on the skin). No bone is stored finer than the file's settings: spending more bits on
// the heavy bones cost zstd about a bit per bit, more than the light ones saved (docs/rig_file.md).
//
// The decoders need none of this (the rotation filter keeps each quaternion's scale in its fourth
// component, and every translation stays an integer count of the file's translation step, the
// unit below); the file states it per bone in META (version 9) so that a reader can report it and
// `add-clip` can store new clips at it.
#pragma once

#include <vector>

#include "ossify/formats/rig.h"

namespace ossify {

struct TrackPrecision {
  std::vector<int> rotation_bits;      // J: meshopt_encodeFilterQuat's bits for bone j, in [max(4, b − 6), b]
  std::vector<int> translation_shift;  // J, 0..6: bone j's translations are multiples of 2^shift units
  double translation_unit = 0;         // scene units: the step the file states
};

// The precision of every bone of `rig` (its rest positions, skin and joints) for the file's
// `rotation_bits` b (4..16, clamped) and translation step `translation_step` (> 0, scene units),
// as above. A bone that carries no vertex takes the coarsest setting (its error moves nothing; its
// children are stored against its decoded transform). `per_bone` false gives every bone b and the
// unit. The unit is translation_step, or `min_unit` where that is larger (the int32 range of the
// largest local translation). Deterministic; never fails.
TrackPrecision track_precision(const Rig& rig, int rotation_bits, double translation_step, double min_unit,
                               bool per_bone = true);

}  // namespace ossify
