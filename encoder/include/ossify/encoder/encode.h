// The whole encoder: MeshAnimation -> Rig (clustering, skin weights, refinement, skeleton).
#pragma once

#include <optional>
#include <string_view>
#include <vector>

#include "ossify/encoder/bone_reseeding.h"
#include "ossify/encoder/face_clustering.h"
#include "ossify/encoder/joint_attachment.h"
#include "ossify/encoder/refinement.h"
#include "ossify/encoder/skeleton.h"
#include "ossify/formats/metrics.h"
#include "ossify/formats/rig.h"

namespace ossify::encoder {

// With neither `bones` nor `tolerance` set, the encoder searches for the smallest bone count whose
// refined rig reaches kDefaultTolerance erms, up to kMaxSearchBones.
inline constexpr double kDefaultTolerance = 1.5;
// An erms at which a rig reproduces its input to 1e-5 of the diagonal (20 µm on a 2 m character):
// nothing a viewer or the rig file's quantization could tell apart. With a fixed bone count the
// idle-bone restarts and the re-seeding, which can only lower the error, stop there.
inline constexpr double kNegligibleErms = 0.01;
inline constexpr int kMaxSearchBones = 64;

// Peak bytes of the dense tables the skinning and the refinement keep for V vertices and J bones:
// the transform step's 4x4 double moment and flag per ordered pair of bones (129 bytes per pair),
// and the weight solve's 13 doubles per pair (105 bytes with its flags) beside every vertex's
// products with every bone (8 bytes each), with some margin.
double encoder_table_bytes(size_t vertex_count, size_t bone_count);

struct EncodeOptions {
  int bones = 0;              // > 0: exactly this many bones (capped at the triangle count)
  double tolerance = -1;      // > 0: smallest bone count whose rig meets this erms
  int max_bones = kMaxSearchBones;
  int max_influences = 4;
  int refine_iterations = 40; // per phase, support steps included; 0: the paper's pipeline alone
  // RefineOptions::support_steps: cheap steps that refit weights on each vertex's bones between
  // two full weight steps. 0: every step full.
  int support_steps = 0;
  bool enforce_locality = true;
  bool thorough_refine = false;  // RefineOptions::thorough
  bool extrapolate = false;         // RefineOptions::extrapolate
  bool merge_failed_steps = false;  // RefineOptions::merge_failed_steps
  // After refining, this many kept rounds of reseed_bones (each a restart of the most redundant
  // bone on half of the worst-fitted bone's region, then a short refinement that first settles
  // without locality, kept only when it fits better; one round more is tried where one is
  // rejected; then a full refinement). A rig with idle bones gets its idle restarts
  // (restart_idle_bones) first, from the finished refinement, and the rounds start from that. With
  // the bone-count search, every candidate count is re-seeded and judged by its re-seeded error.
  // None runs with refine_iterations = 0, or once the rig is within its tolerance (the search's,
  // else kNegligibleErms). 0 turns it off (CLI: --reseed 0).
  int reseed_rounds = 1;
  // After the refinement (and the re-seeding, if any), a rig with idle bones (weights summing to
  // less than one vertex's: the refinement can starve a bone whose neighbours fit its triangles
  // better) restarts them,
  // lightest first, on the worst-fitted patches, up to 4 rounds while one is idle (a restart can
  // starve another bone), keeping the rounds that fit better (reseed_bones with
  // ReseedOptions::idle_only); rigs without idle bones, or within their tolerance, are untouched.
  // Idle means under max(1, a tenth of an average bone's share) of weight (idle_bones).
  // CLI: --keep-idle-bones.
  bool restart_idle_bones = true;
  // The idle restarts and the re-seeding rounds leave their kept rounds unfinished, and one full
  // refinement after the last of them finishes the fit, instead of one after each stage. Off by
  // default: faster where both stages keep rounds, but the extracted joints move away from the true
  // ones (docs/encoder.md, "Stopping rules"). CLI: --finish-once.
  bool finish_once = false;
  // With re-seeding, the refinement before the rounds stops once its relative gain per iteration
  // falls below this, instead of RefineOptions::min_relative_improvement (1e-3): the rounds and the
  // full refinement after them carry the fit on; when no round is kept, or when the rig has idle
  // bones to restart first, the refinement goes on from where it stopped, to where it would have
  // ended. Not with thorough_refine or support_steps, whose loops cannot be resumed exactly.
  double reseed_after_gain = 2e-3;
  // attach_joints() after the skeleton: every child's joint stays on its parent in every frame
  // (fixed bone lengths), at some cost in error. Off by default.
  bool attach_joints = false;
  // polish_rig() after the skeleton, up to this many iterations (stopping below 3e-4 relative
  // gain): steps of the transforms and of every vertex's weights on its bones, which keep the
  // skeleton describing the rig, and the joints stay where the refined bones' motions put them.
  // 0 turns it off; it never runs with attach_joints (whose refit fixes the bone lengths) or with
  // refine_iterations = 0.
  int polish_iterations = 20;
  // In each polish step, two passes of grow_weights_from_neighbours up to max_influences (each pass
  // one more bone at most per vertex, refinement.cpp says why two): a vertex may take a
  // bone from a mesh neighbour that already shares a vertex with each of its bones. No bone is
  // lost and no new pair of bones comes to share a vertex, so locality and the skeleton hold.
  bool polish_growth = true;
  // Each polish step carried on by extrapolation, kept where it fits better (polish_rig's
  // `extrapolate`). The tree and the joints are built before the polish, so it cannot move them
  // (moving them is why RefineOptions::extrapolate is off by default).
  bool polish_extrapolate = true;
  // Encode four times and keep the fit with the lowest erms: the default schedule (one
  // re-seeding round), these options with and without thorough_refine, and the default schedule
  // with thorough_refine, extrapolate and merge_failed_steps. Ties go to the earlier.
  // Effort::kBest sets it, with reseed_rounds = 2.
  bool best_of_schedules = false;
  bool stop_after_clustering = false;  // rig has bones and one rigid bone per triangle's vertices
  int threads = 0;
  // A bone count whose dense tables (encoder_table_bytes) need more than this is refused before
  // any work, instead of being killed by the system. 0: the memory available when encode() starts
  // (MemAvailable in /proc/meminfo, lowered to the headroom of the process's control groups: a
  // container's or CI job's limit; else the physical memory).
  size_t memory_limit_bytes = 0;
  ClusteringOptions clustering;  // target_clusters and threads are set from the fields above
  SkeletonOptions skeleton;
};

struct EncodeTimings {
  double clustering = 0, skinning = 0, refine = 0, reseed = 0, idle_restarts = 0, skeleton = 0, attach_joints = 0, polish = 0,
         total = 0;
};

struct EncodeResult {
  Rig rig;
  ErrorMetrics metrics;            // of the rig as built (float tracks), over every input frame
  double paper_erms = 0;           // erms before refinement (the paper's pipeline)
  EncodeTimings time;
  RefineReport refine;
  PolishReport polish;             // empty unless the polish ran
  std::optional<ReseedReport> reseed;  // with EncodeOptions::reseed_rounds
  std::optional<ReseedReport> idle_restarts;  // when EncodeOptions::restart_idle_bones found idle bones
  std::optional<JointRefitReport> joint_refit;  // with EncodeOptions::attach_joints
  double free_erms = 0;            // with attach_joints: erms before the joints were attached
  int lloyd_moves = 0;
  int joined_components = 0;
  size_t pieces = 0;          // connected pieces of the (welded) mesh's triangles
  size_t piece_bridges = 0;   // vertex pairs joining them (piece_bridges.h); 0 for one piece
  // (bones, erms) tried by the bone-count search, in order. A count that met the tolerance before
  // its refinement ended shows the erms it stopped at; the chosen count shows its finished fit's.
  std::vector<std::pair<int, double>> tolerance_search;
  double tolerance = 0;  // the erms the bone-count search looked for; 0 when the count was given
};

// How long the encoder works on a fit: presets of the research switches of EncodeOptions
// (refine_iterations, reseed_rounds, polish_iterations, thorough_refine), which a caller can still
// set one by one afterwards. What each sets and what it measured is in docs/encoder.md, "Effort".
//   kFast:    no re-seeding, 10 refinement iterations, 5 polish steps;
//   kDefault: EncodeOptions as declared;
//   kBest:    two re-seeding rounds, and best_of_schedules: the closest of four fits.
enum class Effort { kFast, kDefault, kBest };

// `base` with the switches of `effort` set; the bone count, tolerance, influences, threads and
// every other field are kept.
EncodeOptions with_effort(EncodeOptions base, Effort effort);

// "fast", "default" or "best"; nothing for any other name.
std::optional<Effort> effort_from_name(std::string_view name);

// Encodes `animation`. Deterministic for a given input and options, at any thread count.
// Errors name the animation: no triangles or frames, bad options, cancelled through `progress`.
Result<EncodeResult> encode(const MeshAnimation& animation, const EncodeOptions& options, const ProgressFn& progress = {});

}  // namespace ossify::encoder
