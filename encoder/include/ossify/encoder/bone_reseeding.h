// Beyond the paper, after Le & Deng's SSDR bone re-initialisation: the greedy clustering can spend
// two bones on one rigid part and none on another. Each round retires the bone whose motion its
// neighbour reproduces best, restarts it on the worse-fitted half of the worst-fitted bone's
// region, and refines again; the round is kept only when the refined rig fits better.
// Index letters: i vertex, j bone, k frame.
#pragma once

#include <cstdint>
#include <vector>

#include "ossify/encoder/refinement.h"
#include "ossify/encoder/rigid_record.h"
#include "ossify/encoder/skin_weights.h"
#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/progress.h"
#include "ossify/formats/result.h"

namespace ossify::encoder {

struct ReseedOptions {
  int max_rounds = 4;            // rounds tried, kept or not
  int max_kept_rounds = 0;       // > 0: the rounds also end once this many are kept
  double min_relative_gain = 1e-3;  // a round must lower the squared error by at least this fraction
  RefineOptions refine;          // the refinement after the rounds, when one was kept
  // Each round's own refinement runs at most this many iterations per phase (0: refine's own
  // cap): enough to tell whether a restart helps, and the full refinement finishes the last kept
  // one.
  int trial_iterations = 10;
  // Each round's refinement first settles without locality (RefineOptions::free_phase_iterations,
  // trial_iterations of them) when `refine` enforces it and is not thorough. A bone restarted on
  // a patch can otherwise only creep outwards a ring of vertices per iteration, and the round is
  // judged before it has reached the part it fits.
  bool free_phase_trials = true;
  // Restart only idle bones (idle_bones): the rounds end when none is left (or after max_rounds).
  bool idle_only = false;
  // A retired redundant bone restarts on half of the worst-fitted bone's region (step 2 below),
  // not on a patch around the worst vertex. false: always the patch.
  bool split_worst_bone = true;
  // > 0: no round starts once Σ_k Σ_i ‖v − v′‖² is at or below this (the rig fits within its
  // tolerance; a round could only lower the error).
  double stop_at_error = 0;
  // false: no full refinement after the rounds (ReseedReport::finished stays false when one was
  // kept); the caller finishes the fit once, after every stage that restarts bones.
  bool finish = true;
};

// The idle bones of `skin` (V x 4): those whose weights sum to less than one vertex's or a tenth
// of an average bone's share (Σ_i w_ij < max(1, 0.1 V / J)), lightest first (ties by index).
std::vector<uint32_t> idle_bones(const SkinWeights& skin, size_t bone_count);

struct ReseedReport {
  int rounds_tried = 0;
  int rounds_kept = 0;
  // Σ_k Σ_i ‖v − v′‖² before the first round, then after every kept round (decreasing); the last
  // entry is after the final full refinement when one ran.
  std::vector<double> squared_error;
  std::vector<uint32_t> restarted;  // the bone restarted in each kept round
  // false: a round was kept and no full refinement followed it (ReseedOptions::finish).
  bool finished = true;
};

// Updates `labels` (T), `transforms` (F x J) and `skin` in place when a round helps; leaves them
// as they were otherwise. A round:
//   1. retires the lightest idle bone (idle_bones), if there is one (the refinement can starve a
//      bone; retiring it costs next to nothing), each of its triangles going to the bone with the
//      most weight on the triangle's vertices; else picks, among the pairs of bones that share a vertex, the one
//      whose motions differ least on the vertices either carries
//      (Σ_k Σ_i (w_ix + w_iy) ‖(T_xk − T_yk) ṽ_i‖²), and retires the lighter of the two (by
//      Σ_i w_ij), its triangles going to the other;
//   2. restarts it:
//      - a redundant bone (with split_worst_bone): the bones are taken by their weighted residual
//        (Σ_i w_ij Σ_k ‖v − v′‖²), largest first, skipping those whose split did not help since
//        the last kept round; the first whose triangles the clustering's merges split in two
//        gives the restarted bone the half its own motion fits worse, with that half's rigid
//        motion. The bone's region then holds two rigid parts, and the restarted bone starts on a
//        whole one of them;
//      - an idle bone, or when no bone splits: on the patch around the vertex with the largest
//        residual (outside the patches of earlier rounds that did not help), the V / 2J vertices
//        nearest it breadth-first, fitted rigidly in every frame (Horn), their triangles labelled
//        with the restarted bone;
//   3. solves the weights and refines (refine_rig with `options.refine`, at most
//      `trial_iterations` per phase, with a free phase when free_phase_trials).
// A round that does not help is dropped and the next one tries the next patch; no round starts
// once the error is at or below `stop_at_error`. After the rounds,
// if one was kept, a full refinement (`options.refine`) finishes the fit (unless `options.finish`
// is false).
// Deterministic. Errors: cancelled via `progress`.
Result<ReseedReport> reseed_bones(const MeshAnimation& animation, std::vector<uint32_t>& labels, size_t bone_count,
                                  std::vector<RigidTransform>& transforms, SkinWeights& skin, const ReseedOptions& options,
                                  const ProgressFn& progress = {});

}  // namespace ossify::encoder
