// Beyond the paper: alternate (a) every bone's rigid transform per frame given the weights (a
// closed-form weighted Horn fit to the residual left by the other bones) and (b) the weights given
// the transforms, until the error stops improving. Index letters: i vertex, j bone, k frame.
#pragma once

#include <vector>

#include "ossify/encoder/rigid_record.h"
#include "ossify/encoder/skin_weights.h"
#include "ossify/formats/mesh_animation.h"
#include "ossify/formats/progress.h"
#include "ossify/formats/result.h"

namespace ossify::encoder {

struct RefineOptions {
  int max_iterations = 40;            // per phase, support steps included; 0 gives the paper's pipeline alone
  // Support steps between two full weight steps. A support step refits each vertex's weights on
  // the bones it already has (refit_weights_on_support) after the transform step: about a third
  // of a full step's cost, and it lets transforms and weights settle before the next support
  // search. 0: every step full.
  int support_steps = 0;
  // The thorough schedule: with locality enforced, first settle the bones without it (phase 1
  // below); in both phases a failed weight step falls back to one that keeps every vertex's
  // bones, and only the relative gain ends a phase. About twice the refinement's time.
  bool thorough = false;
  // > 0, with locality enforced and not `thorough`: a first phase of at most this many iterations
  // without locality, as `thorough` has, then the usual loop (no fallback in either). Re-seeding
  // trials use it (ReseedOptions::free_phase_trials): a bone restarted on a small patch cannot
  // grow past the vertices that carry it under the locality rule, and one unconstrained phase
  // lets it reach the part it fits before the rule applies again.
  int free_phase_iterations = 0;
  double min_relative_improvement = 1e-3;
  // After each kept full weight step, try the step carried on: every vertex's weights moved on by
  // a factor times their last change (where its bones stay the same, no weight losing more than a
  // quarter: extrapolate_weights in weight_steps.h), the transforms refitted, kept only where that
  // fits better. The factor starts at extrapolation_start, grows by half after a kept try (to at
  // most 16) and halves after a failed one (to at least 1). The alternation converges linearly,
  // slowly where bones share vertices, and this cuts the iterations it needs (the Fox's Walk
  // without locality: 40 of them reach what the plain loop reaches in about 150). Off by default:
  // on the datasets it fits closer but moves the extracted joints away from the true ones
  // (docs/encoder.md, "Extrapolated and merged weight steps").
  bool extrapolate = false;
  // With locality: a weight step that fails (with the new labels and the old) is merged into the
  // skin before it (merge_weight_steps in weight_steps.h) instead of being dropped, so the loop
  // ends on its gain, not at the first failure. Off by default, for the same reason.
  bool merge_failed_steps = false;
  double extrapolation_start = 1.0;  // RefineReport::extrapolation, to resume a loop exactly
  // > 0: stop once Σ_k Σ_i ‖v − v′‖² is at or below this, after a full weight step that lowered
  // it, even before the gain falls below min_relative_improvement. The bone-count search asks
  // each count only whether it meets the tolerance, and the error never rises again. Ignored with
  // `thorough`, free_phase_iterations or support steps, whose loops could not be resumed exactly.
  double stop_at_error = 0;
  SkinningOptions skinning;
};

// Why a refinement ended (RefineReport::stop).
enum class RefineStop {
  kNotRun,            // max_iterations 0: the input state is returned
  kConverged,         // the relative gain per iteration fell below min_relative_improvement
  kWeightStepFailed,  // a weight step (with the new labels and the old) would have raised the error
  kIterationCap,      // max_iterations ran out while the gain was still above the bound
  kReachedError,      // the error fell to stop_at_error
};
// "not_run", "converged", "weight_step_failed", "iteration_cap", "reached_error": the JSON's
// `stop_reason`.
const char* refine_stop_name(RefineStop stop);

struct RefineReport {
  // Σ_k Σ_i ‖v − v′‖² of the returned kind of rig: the input state, then (with locality) the
  // projected first-phase state where it was better, then every iteration. Never increasing.
  std::vector<double> squared_error;
  int iterations = 0;
  // The first phase, without locality: its own error sequence (never increasing) and length.
  std::vector<double> unconstrained_error;
  int unconstrained_iterations = 0;
  // The loop stopped at options.stop_at_error. refine_rig again on the returned state, with
  // max_iterations less `iterations`, goes on exactly as the loop would have.
  bool stopped_at_error = false;
  // The last iteration was a kept full weight step (no support steps, no `thorough`): refine_rig
  // again on the returned state, with what is left of max_iterations and a lower
  // min_relative_improvement, goes on exactly as one loop with that gain would have. The
  // re-seeding's early start relies on it when no round is kept.
  bool resumable = false;
  double extrapolation = 1.0;  // the factor the next full step's extrapolation would try
  RefineStop stop = RefineStop::kNotRun;  // why the last loop (phase 2 with locality) ended
};

// Σ_k Σ_i ‖Σ_s w_is (R_jk v_i + t_jk) − v_ik‖² for a skin and F x J transforms.
double skinning_squared_error(const MeshAnimation& animation, const SkinWeights& skin,
                              const std::vector<RigidTransform>& transforms, size_t bone_count, int threads = 0);

// Refines `transforms` (F x J), `skin` and `labels` (T) in place, in two phases of alternation:
// (a) the transforms given the weights, then (b) the weights given the transforms.
//   1. Without locality, up to max_iterations, until the relative gain per iteration since the
//      previous full weight step falls below min_relative_improvement (judged at full steps;
//      `support_steps` cheaper steps run between two full ones). Without locality enforced this is the whole refinement; with
//      it, this phase runs only with `thorough`.
//   2. The weights are validated (locality) and the transforms refitted; from that state, or the
//      input one if it fits better, the loop runs (again) with locality inside each iteration,
//      every triangle moving to the bone that carries most of its weight (the rule's seeds
//      follow the bones).
// A vertex keeps its previous weights where a new solve fits it worse. A weight step that would
// raise the error is retried with the old labels (with `merge_failed_steps`, merged into the old
// skin first, and the retry merged too), then dropped (the transform step alone is an exact
// minimiser) or, with `thorough`, replaced by a step that keeps every vertex's bones (which cannot
// break locality), so the error never increases within a phase. Without `thorough`, a phase also
// ends at the first weight step that fails so.
// Errors: cancelled via `progress`.
Result<RefineReport> refine_rig(const MeshAnimation& animation, std::vector<uint32_t>& labels, size_t bone_count,
                                std::vector<RigidTransform>& transforms, SkinWeights& skin, const RefineOptions& options,
                                const ProgressFn& progress = {});

// The polish after the skeleton (EncodeOptions::polish_iterations): steps of the transforms, then
// every vertex's weights refitted on the bones it already has, then, when grow_to_influences > 1,
// two passes of grow_weights_from_neighbours up to that many influences, until the relative gain
// falls below `min_relative_improvement` or after `max_iterations`. With `extrapolate`, each step
// is then carried on by a factor times its change, and kept where that fits better: the weights
// as RefineOptions::extrapolate moves them, the transforms along their own change (quaternions
// renormalised); the factor starts at 1, grows by half after a kept try (to at most 16) and halves
// after a failed one. The alternation converges linearly, and this cuts the steps the polish
// needs for one error evaluation per step. No vertex loses a bone and no
// two bones come to share a vertex that shared none, so the skeleton built before it (the tree
// from the bone graph, the root from the weights) still describes the rig, and the locality rule
// still holds.
struct PolishReport {
  std::vector<double> squared_error;  // the input state, then every kept iteration; never increasing
  int iterations = 0;
  size_t grown = 0;  // bones gained by vertices, summed over the growth passes and iterations
  int extrapolated = 0;  // steps whose extrapolation was kept
};
// Errors: cancelled via `progress` (stage "polish").
Result<PolishReport> polish_rig(const MeshAnimation& animation, size_t bone_count, std::vector<RigidTransform>& transforms,
                                SkinWeights& skin, int max_iterations, double min_relative_improvement, int threads = 0,
                                const ProgressFn& progress = {}, int grow_to_influences = 0, bool extrapolate = false);

// The bone transforms (F x J) that fit `animation` with `skin` held as it is: each bone's rigid
// fit to the vertices it carries, weighted by their weights, then sweeps of the refinement's
// transform step (each the exact minimiser of every bone given the others) until the relative
// gain per sweep falls below `min_relative_improvement` or after `max_sweeps`, then up to
// `newton_steps` damped Gauss-Newton steps on each frame's bones together (every bone moves at
// once, where the sweeps, one bone at a time, converge linearly wherever bones share vertices;
// docs/encoder.md, "Fitting added clips"). For clips added to a finished rig (`ossify add-clip`).
// Errors: a skin that does not match the animation or names a bone ≥ bone_count.
struct TransformFit {
  std::vector<RigidTransform> transforms;  // F x J, frame-major
  std::vector<double> squared_error;       // the start, then every sweep, then after the Newton steps; never increasing
  int sweeps = 0;
  int newton_steps = 0;                    // the most any frame took
};
Result<TransformFit> fit_transforms(const MeshAnimation& animation, const SkinWeights& skin, size_t bone_count,
                                    int max_sweeps = 10, double min_relative_improvement = 1e-6, int threads = 0,
                                    int newton_steps = 10);

// Each triangle goes to the bone with the most weight over its three vertices; a bone that would
// lose every triangle keeps its old ones (`labels`, T). The locality rule's seeds. The result
// does not depend on `threads` (0: all cores).
std::vector<uint32_t> relabel_triangles(const MeshAnimation& animation, const SkinWeights& skin, size_t bone_count,
                                        const std::vector<uint32_t>& labels, int threads = 0);

}  // namespace ossify::encoder
