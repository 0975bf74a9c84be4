#include "ossify/encoder/encode.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>

#include "ossify/encoder/piece_bridges.h"
#include "ossify/formats/rig_pose.h"
#include "ossify/formats/rig_reconstruction.h"
#include "ossify/formats/weld.h"
#include "available_memory.h"
#include "transform_math.h"

namespace ossify::encoder {

namespace {

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

// The polish's stop: the relative gain per step below which it ends.
constexpr double kPolishMinGain = 3e-4;

double erms_of(const MeshAnimation& a, double squared_error, double diag) {
  const double n = 3.0 * double(a.frame_count()) * double(a.vertex_count());
  return diag > 0 && n > 0 ? 1000.0 * std::sqrt(squared_error) / (std::sqrt(n) * diag) : 0.0;
}

// Rounds of idle-bone restarts at most (EncodeOptions::restart_idle_bones): one restart can starve
// another bone, which the next round restarts; Fox Survey at 24 bones kept 4 of 4.
constexpr int kMaxIdleRestarts = 4;

struct Fit {
  std::vector<uint32_t> labels;
  std::vector<RigidTransform> transforms;
  SkinWeights skin;
  RefineReport refine;
  std::optional<ReseedReport> reseed, idle_restarts;
  double paper_sq = 0;
  double final_sq = 0;  // Σ_k Σ_i ‖v − v′‖² after the refinement and the re-seeding
  bool partial = false;  // the refinement stopped at the search's tolerance: neither finished nor re-seeded
};

SkinningOptions skinning_options(const EncodeOptions& o) {
  SkinningOptions so;
  so.max_influences = o.max_influences;
  so.enforce_locality = o.enforce_locality;
  so.threads = o.threads;
  return so;
}

RefineOptions refine_options(const EncodeOptions& o) {
  RefineOptions ro;
  ro.max_iterations = o.refine_iterations;
  ro.thorough = o.thorough_refine;
  ro.support_steps = o.support_steps;
  ro.extrapolate = o.extrapolate;
  ro.merge_failed_steps = o.merge_failed_steps;
  ro.skinning = skinning_options(o);
  return ro;
}

// A refinement resumed from where `into` stopped: one trace, as if the loop had not stopped (the
// resumed trace's first entry is the state it started from).
void append_refinement(RefineReport& into, const RefineReport& resumed) {
  into.iterations += resumed.iterations;
  into.squared_error.insert(into.squared_error.end(), resumed.squared_error.begin() + 1, resumed.squared_error.end());
  into.stopped_at_error = resumed.stopped_at_error;
  into.resumable = resumed.resumable;
  into.extrapolation = resumed.extrapolation;
  if (resumed.iterations > 0) into.stop = resumed.stop;
}

// reseed_bones on `f` (`rounds` at most, only idle bones if `idle_only`) with the encoder's
// refinement settings; adds its time to `seconds`.
Result<ReseedReport> reseed_fit(const MeshAnimation& a, size_t J, const EncodeOptions& o, int rounds, bool idle_only, Fit& f,
                                double enough_sq, double& seconds, const ProgressFn& progress) {
  const auto t = std::chrono::steady_clock::now();
  ReseedOptions rs;
  // The re-seeding keeps `rounds` rounds and may reject one on the way: a round that does not help
  // says only that its bone's restart did not, and the next bone's may. The idle restarts try
  // `rounds` in all.
  rs.max_rounds = idle_only ? rounds : rounds + 1;
  rs.max_kept_rounds = idle_only ? 0 : rounds;
  rs.idle_only = idle_only;
  rs.refine = refine_options(o);
  rs.stop_at_error = enough_sq;
  rs.finish = !o.finish_once;
  auto re = reseed_bones(a, f.labels, J, f.transforms, f.skin, rs, progress);
  seconds += seconds_since(t);
  if (re) f.final_sq = re->squared_error.back();
  return re;
}

// The refinement of `f` from its current state (up to what is left of its iterations, stopping
// at `stop_at_sq` when > 0: RefineOptions::stop_at_error), then the re-seeding unless the
// refinement stopped there. A fit whose refinement stopped is `partial`; finish it by calling
// this again with no stop. The idle restarts and the re-seeding rounds run only while the squared
// error is above `enough_sq` (the rig fits within its tolerance there: they could only lower it).
Status refine_and_reseed(const MeshAnimation& a, size_t J, const EncodeOptions& o, double stop_at_sq, double enough_sq,
                         Fit& f, EncodeTimings& time, const ProgressFn& progress) {
  auto t = std::chrono::steady_clock::now();
  RefineOptions ro = refine_options(o);
  ro.max_iterations = o.refine_iterations - f.refine.iterations;
  ro.stop_at_error = stop_at_sq;
  if (f.partial) ro.extrapolation_start = f.refine.extrapolation;
  // Only loops that can be resumed exactly stop early ahead of the re-seeding (RefineReport::resumable).
  if (o.reseed_rounds > 0 && !o.thorough_refine && o.support_steps == 0) ro.min_relative_improvement = o.reseed_after_gain;
  auto rep = refine_rig(a, f.labels, J, f.transforms, f.skin, ro, progress);
  if (!rep) return rep.error();
  if (f.partial)
    append_refinement(f.refine, *rep);
  else
    f.refine = std::move(*rep);
  time.refine += seconds_since(t);
  f.final_sq = f.refine.squared_error.back();
  f.partial = f.refine.stopped_at_error;
  if (f.partial || o.refine_iterations <= 0) return {};
  // The refinement stopped at reseed_after_gain: finish it as the refinement alone would have, from
  // where it stopped, unless it would have stopped there too.
  auto finish_refinement = [&]() -> Status {
    const RefineOptions plain = refine_options(o);
    const std::vector<double>& e = f.refine.squared_error;
    const double last_gain = e.size() >= 2 && e[e.size() - 2] > 0 ? (e[e.size() - 2] - e.back()) / e[e.size() - 2] : 0.0;
    if (!f.refine.resumable || f.refine.iterations >= o.refine_iterations || last_gain < plain.min_relative_improvement) return {};
    t = std::chrono::steady_clock::now();
    RefineOptions rest = plain;
    rest.max_iterations = o.refine_iterations - f.refine.iterations;
    rest.extrapolation_start = f.refine.extrapolation;
    auto more = refine_rig(a, f.labels, J, f.transforms, f.skin, rest, progress);
    if (!more) return more.error();
    append_refinement(f.refine, *more);
    time.refine += seconds_since(t);
    f.final_sq = f.refine.squared_error.back();
    return {};
  };
  // With finish_once, the stage that last kept a round without a full refinement after it: the
  // refinement that finishes the fit reports as part of it.
  ReseedReport* unfinished = nullptr;
  double* unfinished_seconds = nullptr;
  auto restart_idle = [&]() -> Status {
    if (!o.restart_idle_bones || f.final_sq <= enough_sq || idle_bones(f.skin, J).empty()) return {};
    auto re = reseed_fit(a, J, o, kMaxIdleRestarts, true, f, enough_sq, time.idle_restarts, progress);
    if (!re) return re.error();
    const bool left_unfinished = !re->finished;
    if (!f.idle_restarts) {
      f.idle_restarts = std::move(*re);
      if (left_unfinished) unfinished = &*f.idle_restarts, unfinished_seconds = &time.idle_restarts;
      return {};
    }
    ReseedReport& into = *f.idle_restarts;  // a second pass, after the re-seeding rounds
    into.rounds_tried += re->rounds_tried, into.rounds_kept += re->rounds_kept;
    into.squared_error.insert(into.squared_error.end(), re->squared_error.begin() + 1, re->squared_error.end());
    into.restarted.insert(into.restarted.end(), re->restarted.begin(), re->restarted.end());
    if (left_unfinished) unfinished = &into, unfinished_seconds = &time.idle_restarts;
    return {};
  };
  auto stages = [&]() -> Status {
    if (o.reseed_rounds > 0) {
      // Idle bones first get the restarts the defaults give them, from the finished refinement; the
      // rounds then start from that rig and are judged against it (rounds taken from the early stop
      // spend themselves on the idle bones: docs/encoder.md).
      const bool idle_first = o.restart_idle_bones && !idle_bones(f.skin, J).empty();
      if (idle_first || f.final_sq <= enough_sq)
        if (Status st = finish_refinement(); !st) return st;
      if (idle_first)
        if (Status st = restart_idle(); !st) return st;
      if (f.final_sq <= enough_sq) {
        f.reseed = ReseedReport{};  // no round was needed
        f.reseed->squared_error = {f.final_sq};
        return {};
      }
      auto re = reseed_fit(a, J, o, o.reseed_rounds, false, f, enough_sq, time.reseed, progress);
      if (!re) return re.error();
      f.reseed = std::move(*re);
      if (!f.reseed->finished) unfinished = &*f.reseed, unfinished_seconds = &time.reseed;
      // No round kept after the early stop: the rig is the refinement stopped at reseed_after_gain.
      if (!idle_first && f.reseed->rounds_kept == 0)
        if (Status st = finish_refinement(); !st) return st;
      // Neither the idle restarts nor the rounds changed the rig: a second pass would try the
      // same patches from the same state, and reject them again.
      if (idle_first && f.idle_restarts && f.idle_restarts->rounds_kept == 0 && f.reseed->rounds_kept == 0) return {};
    }
    // Last, whatever came before: a re-seeding round can starve a bone too.
    return restart_idle();
  };
  if (Status st = stages(); !st) return st;
  if (!unfinished) return {};
  // One full refinement finishes every kept round (finish_once).
  t = std::chrono::steady_clock::now();
  auto last = refine_rig(a, f.labels, J, f.transforms, f.skin, refine_options(o), progress);
  if (!last) return last.error();
  *unfinished_seconds += seconds_since(t);
  f.final_sq = last->squared_error.back();
  unfinished->squared_error.back() = f.final_sq;
  unfinished->finished = true;
  return {};
}

Result<Fit> fit_bones(const MeshAnimation& a, std::vector<uint32_t> labels, size_t J, std::vector<RigidTransform> transforms,
                      const EncodeOptions& o, double enough_sq, EncodeTimings& time, const ProgressFn& progress,
                      double stop_at_sq = 0) {
  Fit f;
  f.labels = std::move(labels);
  f.transforms = std::move(transforms);
  auto t = std::chrono::steady_clock::now();
  f.skin = solve_skin_weights(a, f.labels, J, f.transforms, skinning_options(o));
  time.skinning += seconds_since(t);
  f.paper_sq = skinning_squared_error(a, f.skin, f.transforms, J, o.threads);
  if (Status st = refine_and_reseed(a, J, o, stop_at_sq, enough_sq, f, time, progress); !st) return Error{st.message()};
  return f;
}

}  // namespace

EncodeOptions with_effort(EncodeOptions o, Effort effort) {
  const EncodeOptions plain;
  o.refine_iterations = plain.refine_iterations, o.reseed_rounds = plain.reseed_rounds;
  o.polish_iterations = plain.polish_iterations, o.thorough_refine = plain.thorough_refine;
  if (effort == Effort::kFast) o.reseed_rounds = 0, o.refine_iterations = 10, o.polish_iterations = 5;
  o.best_of_schedules = effort == Effort::kBest;
  if (effort == Effort::kBest) o.reseed_rounds = 2;
  return o;
}

std::optional<Effort> effort_from_name(std::string_view name) {
  if (name == "fast") return Effort::kFast;
  if (name == "default") return Effort::kDefault;
  if (name == "best") return Effort::kBest;
  return std::nullopt;
}

double encoder_table_bytes(size_t V, size_t J) {
  const double j = double(J), jp = double((J + 7) / 8 * 8);  // the weight solve pads the bones
  return std::max(136.0 * j * j, 105.0 * j * j + 8.0 * double(V) * jp);
}

Result<EncodeResult> encode(const MeshAnimation& input, const EncodeOptions& o, const ProgressFn& progress) {
  const auto start = std::chrono::steady_clock::now();
  if (o.best_of_schedules) {
    EncodeOptions plain = o, thorough = o, usual = o;
    plain.best_of_schedules = thorough.best_of_schedules = usual.best_of_schedules = false;
    thorough.thorough_refine = true;
    usual.reseed_rounds = EncodeOptions{}.reseed_rounds, usual.thorough_refine = false;
    EncodeOptions accelerated = usual;
    accelerated.thorough_refine = accelerated.extrapolate = accelerated.merge_failed_steps = true;
    auto same = [](const EncodeOptions& x, const EncodeOptions& y) {
      return x.reseed_rounds == y.reseed_rounds && x.thorough_refine == y.thorough_refine && x.extrapolate == y.extrapolate &&
             x.merge_failed_steps == y.merge_failed_steps;
    };
    std::optional<EncodeResult> best;
    EncodeTimings sum;
    const EncodeOptions* schedules[] = {&usual, &plain, &thorough, &accelerated};
    for (size_t n = 0; n < std::size(schedules); ++n) {
      const EncodeOptions* v = schedules[n];
      bool repeated = false;
      for (size_t m = 0; m < n; ++m) repeated |= same(*v, *schedules[m]);
      if (repeated) continue;
      auto r = encode(input, *v, progress);
      if (!r) return r.error();
      const EncodeTimings& t = r->time;
      sum.clustering += t.clustering, sum.skinning += t.skinning, sum.refine += t.refine, sum.reseed += t.reseed;
      sum.idle_restarts += t.idle_restarts, sum.skeleton += t.skeleton, sum.attach_joints += t.attach_joints;
      sum.polish += t.polish;
      if (!best || r->metrics.erms < best->metrics.erms) best = std::move(*r);
    }
    best->time = sum;  // every stage over the fits
    best->time.total = seconds_since(start);
    return std::move(*best);
  }
  if (input.triangle_count() == 0) return Error{input.name + ": no triangles to encode"};
  if (input.frame_count() == 0) return Error{input.name + ": no frames to encode"};
  // Seams and unindexed meshes split vertices that move together, which cuts the face adjacency
  // the clustering and the locality rule rely on. Fit on the welded mesh; the rig keeps the input's
  // vertices, each with the weights of its welded vertex.
  WeldResult weld = weld_coincident_vertices(input);
  const bool welded = weld.animation.vertex_count() < input.vertex_count();
  const MeshAnimation& a = welded ? weld.animation : input;
  if (o.max_influences < 1 || o.max_influences > 4) return Error{"--max-influences must be 1..4"};
  if (o.reseed_rounds < 0) return Error{"--reseed must be >= 0"};
  if (!(o.reseed_after_gain > 0)) return Error{"the gain that ends the refinement before re-seeding must be > 0"};
  if (o.refine_iterations < 0) return Error{"--refine must be >= 0"};
  if (o.support_steps < 0) return Error{"--support-steps must be >= 0"};
  if (o.polish_iterations < 0) return Error{"--polish must be >= 0"};
  const double diag = bounding_box_diagonal(input.rest);
  const size_t T = a.triangle_count();
  EncodeResult out;

  // Clustering: straight to the bone count, or down to one bone for the tolerance search, whose
  // merge hierarchy then yields every candidate count without clustering again.
  const bool search = o.bones <= 0;
  const double tolerance = o.tolerance > 0 ? o.tolerance : kDefaultTolerance;
  const int max_bones = std::max(1, std::min<int>(o.max_bones, int(T)));
  ClusteringOptions co = o.clustering;
  co.threads = o.threads;
  co.target_clusters = search ? 1 : std::min<int>(o.bones, int(T));
  if (search) co.lloyd_sweeps = 0;
  if (!o.stop_after_clustering) {
    const size_t J = size_t(search ? max_bones : co.target_clusters), V = a.vertex_count();
    const double need = encoder_table_bytes(V, J);
    const size_t limit = o.memory_limit_bytes > 0 ? o.memory_limit_bytes : detail::available_memory_bytes();
    if (limit > 0 && need > double(limit)) {
      auto amount = [](double bytes) {
        char b[32];
        if (bytes >= 1e9)
          std::snprintf(b, sizeof b, "%.1f GB", bytes / 1e9);
        else
          std::snprintf(b, sizeof b, "%.0f MB", std::max(1.0, bytes / 1e6));
        return std::string(b);
      };
      size_t fit = 0;  // the largest bone count that fits (the tables grow with J)
      for (size_t lo = 1, hi = J; lo <= hi;) {
        const size_t mid = lo + (hi - lo) / 2;
        if (encoder_table_bytes(V, mid) <= double(limit))
          fit = mid, lo = mid + 1;
        else
          hi = mid - 1;
      }
      return Error{input.name + ": " + std::to_string(J) + " bones need about " + amount(need) +
                   " for the encoder's tables over pairs of bones and over vertices and bones (they grow with the square of "
                   "the bone count), more than the " + amount(double(limit)) + " available; " +
                   (fit > 0 ? "at most " + std::to_string(fit) + " bones fit" : "not even one bone fits")};
    }
  }
  {
    const PieceBridges bridges = piece_bridges(a);
    out.pieces = bridges.pieces, out.piece_bridges = bridges.pairs.size();
  }
  auto t = std::chrono::steady_clock::now();
  auto clusters = cluster_faces(a, co, progress);
  if (!clusters) return clusters.error();
  out.time.clustering = seconds_since(t);
  out.lloyd_moves = clusters->lloyd_moves;

  // The squared error of erms e: (e √(3FV) d / 1000)².
  const double points = 3.0 * double(a.frame_count()) * double(a.vertex_count());
  auto squared_error_of = [&](double erms) { return std::pow(erms * std::sqrt(points) * diag / 1000.0, 2); };
  const double negligible_sq = squared_error_of(kNegligibleErms);
  Fit fit;
  size_t J = 0;
  if (!search) {
    J = clusters->errors.size();
    if (o.stop_after_clustering) {
      fit.labels = clusters->labels;
      fit.transforms = clusters->transforms;
    } else {
      auto f = fit_bones(a, clusters->labels, J, clusters->transforms, o, negligible_sq, out.time, progress);
      if (!f) return f.error();
      fit = std::move(*f);
    }
  } else {
    // Binary search for the smallest count meeting the tolerance (the error falls, nearly
    // monotonically, as bones are added). A count's refinement stops as soon as it meets the
    // tolerance (its error never rises again, so the answer is known); only the count chosen is
    // refined on to the end, from where it stopped, which gives the rig a refinement run through
    // would have given.
    const double stop_at_sq = squared_error_of(tolerance) * (1 - 1e-12);
    auto try_count = [&](int n) -> Result<Fit> {
      std::vector<uint32_t> labels = labels_after(clusters->hierarchy, T - size_t(n), T);
      auto tt = std::chrono::steady_clock::now();
      auto tr = fit_cluster_transforms(a, labels, size_t(n), o.threads);
      out.time.clustering += seconds_since(tt);
      return fit_bones(a, labels, size_t(n), tr, o, std::max(negligible_sq, stop_at_sq), out.time, progress, stop_at_sq);
    };
    out.tolerance = tolerance;
    int lo = 1, hi = max_bones;
    std::optional<Fit> best;
    int best_n = 0;
    while (lo <= hi) {
      int mid = lo + (hi - lo) / 2;
      auto f = try_count(mid);
      if (!f) return f.error();
      double e = erms_of(a, f->final_sq, diag);
      out.tolerance_search.push_back({mid, e});
      if (f->partial || e <= tolerance) {
        best = std::move(*f), best_n = mid;
        hi = mid - 1;
      } else {
        lo = mid + 1;
        // The tolerance is out of reach: keep the largest count allowed.
        if (mid == max_bones) best = std::move(*f), best_n = mid;
      }
    }
    fit = std::move(*best);
    J = size_t(best_n);
    if (fit.partial) {
      if (Status st = refine_and_reseed(a, J, o, 0, std::max(negligible_sq, stop_at_sq), fit, out.time, progress); !st)
        return Error{st.message()};
      for (auto& [n, e] : out.tolerance_search)
        if (n == best_n) e = erms_of(a, fit.final_sq, diag);  // the chosen count's finished fit
    }
  }
  if (o.stop_after_clustering) {
    // One rigid bone per vertex: the bone of its first triangle.
    fit.skin.bones.assign(4 * a.vertex_count(), 0);
    fit.skin.weights.assign(4 * a.vertex_count(), 0.0);
    for (size_t tr = 0; tr < T; ++tr)
      for (int m = 0; m < 3; ++m) {
        size_t v = a.triangles[3 * tr + size_t(m)];
        if (fit.skin.weights[4 * v] == 0) fit.skin.bones[4 * v] = uint16_t(fit.labels[tr]), fit.skin.weights[4 * v] = 1;
      }
    for (size_t v = 0; v < a.vertex_count(); ++v)
      if (fit.skin.weights[4 * v] == 0) fit.skin.weights[4 * v] = 1;
    fit.paper_sq = skinning_squared_error(a, fit.skin, fit.transforms, J, o.threads);
    fit.refine.squared_error = {fit.paper_sq};
  }
  out.paper_erms = erms_of(a, fit.paper_sq, diag);
  out.refine = fit.refine;
  out.reseed = fit.reseed;
  out.idle_restarts = fit.idle_restarts;

  // Skeleton, then the rig in topological order.
  t = std::chrono::steady_clock::now();
  Skeleton sk = build_skeleton(a, fit.skin, J, fit.transforms, o.skeleton);
  out.time.skeleton = seconds_since(t);
  out.joined_components = sk.joined_components;
  if (o.attach_joints && !o.stop_after_clustering && J > 1) {
    t = std::chrono::steady_clock::now();
    const SkinningOptions so = skinning_options(o);
    AttachedJoints attached{sk.parents, sk.joints, sk.order};
    auto refit = encoder::attach_joints(a, fit.labels, J, attached, fit.transforms, fit.skin, so, 20, 1e-3, progress);
    if (!refit) return refit.error();
    sk.joints = attached.joints;  // the refit moves them too
    out.free_erms = erms_of(a, refit->free_squared_error, diag);
    out.joint_refit = std::move(*refit);
    out.time.attach_joints = seconds_since(t);
  } else if (o.polish_iterations > 0 && o.refine_iterations > 0 && !o.stop_after_clustering) {
    // After the skeleton, which the polish leaves valid: it keeps every vertex's bones.
    t = std::chrono::steady_clock::now();
    auto polished = polish_rig(a, J, fit.transforms, fit.skin, o.polish_iterations, kPolishMinGain, o.threads, progress,
                               o.polish_growth ? o.max_influences : 0, o.polish_extrapolate);
    if (!polished) return polished.error();
    out.polish = std::move(*polished);
    out.time.polish = seconds_since(t);
  }
  std::vector<uint32_t> new_index(J);
  for (size_t n = 0; n < J; ++n) new_index[sk.order[n]] = uint32_t(n);
  Rig& rig = out.rig;
  if (welded) {
    fit.skin.bones = unweld(fit.skin.bones, weld.original_to_welded, 4);
    fit.skin.weights = unweld(fit.skin.weights, weld.original_to_welded, 4);
  }
  const size_t V = input.vertex_count(), F = input.frame_count();
  rig.rest_positions = input.rest;
  rig.triangles = input.triangles;
  rig.fps = a.fps;
  rig.clips = a.clips;
  if (!rig.clips.empty()) rig.fps = rig.clips[0].fps;
  rig.source_name = a.name;
  rig.source = input.source;
  {
    char settings[256], extra[128] = "";
    if (o.support_steps > 0) std::snprintf(extra, sizeof extra, " support_steps=%d", o.support_steps);
    if (o.reseed_rounds != EncodeOptions{}.reseed_rounds)
      std::snprintf(extra + std::strlen(extra), sizeof extra - std::strlen(extra), " reseed=%d", o.reseed_rounds);
    if (o.polish_iterations != EncodeOptions{}.polish_iterations)
      std::snprintf(extra + std::strlen(extra), sizeof extra - std::strlen(extra), " polish=%d", o.polish_iterations);
    if (!o.polish_growth) std::snprintf(extra + std::strlen(extra), sizeof extra - std::strlen(extra), " polish-keep-bones");
    if (!o.polish_extrapolate) std::snprintf(extra + std::strlen(extra), sizeof extra - std::strlen(extra), " polish-plain");
    if (!o.restart_idle_bones)
      std::snprintf(extra + std::strlen(extra), sizeof extra - std::strlen(extra), " keep-idle-bones");
    if (o.finish_once) std::snprintf(extra + std::strlen(extra), sizeof extra - std::strlen(extra), " finish-once");
    if (o.extrapolate) std::snprintf(extra + std::strlen(extra), sizeof extra - std::strlen(extra), " extrapolate");
    if (o.merge_failed_steps) std::snprintf(extra + std::strlen(extra), sizeof extra - std::strlen(extra), " merge-failed-steps");
    std::snprintf(settings, sizeof settings, "ossify encode bones=%zu max_influences=%d refine=%d locality=%s%s%s%s", J,
                  o.max_influences, o.refine_iterations, o.enforce_locality ? "on" : "off",
                  o.thorough_refine ? " thorough" : "", extra, o.attach_joints ? " attach-joints" : "");
    rig.encoder_settings = settings;
  }
  rig.skin_bones.resize(4 * V);
  rig.skin_weights.resize(4 * V);
  for (size_t i = 0; i < 4 * V; ++i) {
    rig.skin_weights[i] = float(fit.skin.weights[i]);
    rig.skin_bones[i] = fit.skin.weights[i] > 0 ? uint16_t(new_index[fit.skin.bones[i]]) : 0;
  }
  // Float weights re-summed to 1 per vertex.
  for (size_t i = 0; i < V; ++i) {
    float s = 0;
    for (int k = 0; k < 4; ++k) s += rig.skin_weights[4 * i + size_t(k)];
    for (int k = 0; k < 4; ++k) rig.skin_weights[4 * i + size_t(k)] /= s;
  }
  rig.parents.resize(J);
  rig.joints.resize(3 * J);
  rig.bone_names.resize(J);
  for (size_t n = 0; n < J; ++n) {
    uint32_t j = sk.order[n];
    rig.parents[n] = sk.parents[j] < 0 ? -1 : int32_t(new_index[uint32_t(sk.parents[j])]);
    for (int c = 0; c < 3; ++c) rig.joints[3 * n + size_t(c)] = float(sk.joints[3 * j + size_t(c)]);
    char name[32];
    std::snprintf(name, sizeof name, "bone_%02zu", n);
    rig.bone_names[n] = name;
  }
  rig.rotations.resize(4 * F * J);
  rig.translations.resize(3 * F * J);
  for (size_t k = 0; k < F; ++k)
    for (size_t n = 0; n < J; ++n) {
      to_track(fit.transforms[k * J + sk.order[n]], &rig.rotations[4 * (k * J + n)], &rig.translations[3 * (k * J + n)]);
    }

  // Metrics of the rig exactly as built (rig_error's, on the encoder's threads).
  auto metrics = rig_error_within(rig, input, -1, o.threads);
  if (!metrics) return metrics.error();
  out.metrics = **metrics;
  out.time.total = seconds_since(start);
  return out;
}

}  // namespace ossify::encoder
