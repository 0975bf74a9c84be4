#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <thread>
#include <cmath>

#include "ossify/encoder/encode.h"
#include "ossify/formats/metrics.h"
#include "ossify/formats/gltf_bake.h"
#include "ossify/formats/gltf_export.h"
#include "ossify/formats/rig_file.h"
#include "ossify/runtime/fast_skinning_job.h"
#include "ossify/formats/rig_reconstruction.h"
#include "ossify/runtime/gpu_context.h"
#include "ossify/runtime/gpu_renderer.h"
#include "ossify/runtime/gpu_skinner.h"
#include "ossify/runtime/player.h"
#include "ossify/runtime/skinning_job.h"
#include "rig_fixture.h"
#include "synthetic.h"
#include "test_support.h"

using namespace ossify;

namespace {

Rig encoded_tube(MeshAnimation& a) {
  a = test::jointed_tube(3, 6);
  encoder::EncodeOptions o;
  o.bones = 3;
  auto r = encoder::encode(a, o);
  EXPECT_TRUE(r) << r.message();
  return r ? r->rig : Rig{};
}

}  // namespace

TEST(Runtime, PlayerAndCpuSkinningReproduceTheEncodedFrames) {
  MeshAnimation a;
  Rig rig = encoded_tube(a);
  ASSERT_EQ(rig.frame_count(), a.frame_count());
  runtime::Player player(rig);
  std::vector<runtime::Matrix3x4> palette(rig.bone_count());
  std::vector<float> out(rig.rest_positions.size());
  runtime::SkinningJob job{palette, rig.rest_positions, rig.skin_bones, rig.skin_weights, out};
  ASSERT_TRUE(job.Validate());
  ErrorAccumulator acc(rig.vertex_count(), bounding_box_diagonal(rig.rest_positions));
  for (size_t k = 0; k < rig.frame_count(); ++k) {
    ASSERT_TRUE(player.sample(double(k) / rig.fps, runtime::PlaybackMode::kClamp, palette));
    ASSERT_TRUE(job.Run());
    acc.add_frame(a.frame(k), out);
  }
  EXPECT_LT(acc.result().erms, 1e-2);
  EXPECT_EQ(acc.result().frames, a.frame_count());
}

// A game skins its own vertex buffer (the source's, in its order, with seams the rig welded) by
// expanding the skin through the rig's source link: every source vertex lands where its rig
// vertex does.
TEST(Runtime, SkinsTheSourcesOwnVertexBufferThroughTheLink) {
  auto loaded = load_rig(*encode_rig_file(test::seamed_rig()));
  ASSERT_TRUE(loaded) << loaded.message();
  const Rig& rig = *loaded;
  const SourceLink& link = rig.source;
  const size_t S = link.source_vertex_count(rig.vertex_count());
  ASSERT_GT(S, rig.vertex_count()) << "the fixture's source has vertices the rig welded";
  std::vector<float> rest(3 * S), weights(4 * S);
  std::vector<uint16_t> bones(4 * S);
  to_source_order<float>(link, rig.rest_positions, 3, rest);  // a game has these in its own buffer
  to_source_order<uint16_t>(link, rig.skin_bones, 4, bones);
  to_source_order<float>(link, rig.skin_weights, 4, weights);
  runtime::Player player(rig);
  std::vector<runtime::Matrix3x4> palette(rig.bone_count());
  std::vector<float> rig_out(rig.rest_positions.size()), source_out(3 * S);
  runtime::SkinningJob on_rig{palette, rig.rest_positions, rig.skin_bones, rig.skin_weights, rig_out};
  runtime::SkinningJob on_source{palette, rest, bones, weights, source_out};
  ASSERT_TRUE(on_rig.Validate() && on_source.Validate());
  ASSERT_TRUE(player.sample(1.0 / rig.fps, runtime::PlaybackMode::kClamp, palette));
  ASSERT_TRUE(on_rig.Run() && on_source.Run());
  for (size_t s = 0; s < S; ++s)
    for (size_t c = 0; c < 3; ++c) EXPECT_EQ(source_out[3 * s + c], rig_out[3 * link.rig_vertex(s) + c]) << "source vertex " << s;
}

TEST(Runtime, IntegerFramesGiveTheStoredTransformsThroughTheHierarchy) {
  MeshAnimation a;
  Rig rig = encoded_tube(a);
  runtime::Player player(rig);
  const size_t J = rig.bone_count();
  ASSERT_GT(J, 1u);
  ASSERT_GE(*std::max_element(rig.parents.begin(), rig.parents.end()), 0) << "the tube's skeleton has a chain";
  std::vector<runtime::Matrix3x4> palette(J);
  for (size_t k = 0; k < rig.frame_count(); ++k) {
    ASSERT_TRUE(player.sample(double(k) / rig.fps, runtime::PlaybackMode::kClamp, palette));
    for (size_t j = 0; j < J; ++j) {
      const runtime::Matrix3x4 direct = runtime::palette_matrix(&rig.rotations[4 * (k * J + j)], &rig.translations[3 * (k * J + j)]);
      for (int c = 0; c < 12; ++c) EXPECT_NEAR(palette[j].m[c], direct.m[c], 1e-5f) << "frame " << k << " bone " << j;
    }
  }
}

// The joint point of bone j, G_j(q_j), from a palette entry.
std::array<float, 3> joint_point(const runtime::Matrix3x4& m, const float* q) {
  std::array<float, 3> p{};
  for (int r = 0; r < 3; ++r) p[size_t(r)] = m.m[4 * r] * q[0] + m.m[4 * r + 1] * q[1] + m.m[4 * r + 2] * q[2] + m.m[4 * r + 3];
  return p;
}

TEST(Runtime, HalfwaySampleInterpolatesTranslationAndRotation) {
  MeshAnimation a;
  Rig rig = encoded_tube(a);
  runtime::Player player(rig);
  const size_t J = rig.bone_count();
  std::vector<runtime::Matrix3x4> p0(J), p1(J), half(J);
  ASSERT_TRUE(player.sample(1.0 / rig.fps, runtime::PlaybackMode::kClamp, p0));
  ASSERT_TRUE(player.sample(2.0 / rig.fps, runtime::PlaybackMode::kClamp, p1));
  ASSERT_TRUE(player.sample(1.5 / rig.fps, runtime::PlaybackMode::kClamp, half));
  // The root's local translation is its joint point, lerped; its rotation is the nlerp of its own.
  const float* q0 = &rig.joints[0];
  const auto j0 = joint_point(p0[0], q0), j1 = joint_point(p1[0], q0), jh = joint_point(half[0], q0);
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(jh[size_t(c)], 0.5f * (j0[size_t(c)] + j1[size_t(c)]), 1e-5f);
  const float* ra = &rig.rotations[4 * (1 * J)];
  const float* rb = &rig.rotations[4 * (2 * J)];
  const float sign = ra[0] * rb[0] + ra[1] * rb[1] + ra[2] * rb[2] + ra[3] * rb[3] < 0 ? -1.0f : 1.0f;
  float q[4], n = 0;
  for (int c = 0; c < 4; ++c) q[c] = 0.5f * (ra[c] + sign * rb[c]), n += q[c] * q[c];
  for (float& v : q) v /= std::sqrt(n);
  const float zero[3] = {0, 0, 0};
  const runtime::Matrix3x4 expected = runtime::palette_matrix(q, zero);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(half[0].m[4 * r + c], expected.m[4 * r + c], 1e-5f);
  for (size_t j = 0; j < J; ++j) {
    // Every halfway rotation is orthonormal (nlerp renormalises).
    for (int r = 0; r < 3; ++r) {
      float len = 0;
      for (int c = 0; c < 3; ++c) len += half[j].m[4 * r + c] * half[j].m[4 * r + c];
      EXPECT_NEAR(len, 1.0f, 1e-5f);
    }
    // A child's joint is carried by its parent's halfway transform: the hierarchy, not a blend of globals.
    if (rig.parents[j] >= 0) {
      const auto via_child = joint_point(half[j], &rig.joints[3 * j]);
      const auto via_parent = joint_point(half[size_t(rig.parents[j])], &rig.joints[3 * j]);
      const auto c0 = joint_point(p0[j], &rig.joints[3 * j]), pp0 = joint_point(p0[size_t(rig.parents[j])], &rig.joints[3 * j]);
      // Attached at frame 1 as much as at halfway (the encoder does not force attachment exactly).
      float gap_half = 0, gap0 = 0;
      for (int c = 0; c < 3; ++c)
        gap_half = std::max(gap_half, std::fabs(via_child[size_t(c)] - via_parent[size_t(c)])),
        gap0 = std::max(gap0, std::fabs(c0[size_t(c)] - pp0[size_t(c)]));
      EXPECT_LT(gap_half, gap0 + 0.05f) << "bone " << j;
    }
  }
  // Clamp and loop agree inside the clip; a wrong palette size is refused.
  std::vector<runtime::Matrix3x4> looped(J);
  ASSERT_TRUE(player.sample(1.5 / rig.fps + player.duration(), runtime::PlaybackMode::kLoop, looped));
  for (size_t j = 0; j < J; ++j)
    for (int c = 0; c < 12; ++c) EXPECT_NEAR(looped[j].m[c], half[j].m[c], 1e-4f);
  std::vector<runtime::Matrix3x4> small(J - 1);
  EXPECT_FALSE(player.sample(0, runtime::PlaybackMode::kClamp, small));
}

namespace {

// An independent palette at frame position f (between frames k and k + 1), in double precision
// and without rig_pose.h: each bone's local transform at both frames (rotation relative to its
// parent's, its joint point in its parent's frame), the rotation nlerped on the shortest arc and
// the joint point lerped, then composed down the hierarchy. `global_blend` instead nlerps and
// lerps the global transforms: the wrong player the sampling test must catch.
std::vector<std::array<double, 12>> reference_palette(const Rig& rig, double f, bool global_blend = false) {
  const size_t J = rig.bone_count(), F = rig.frame_count();
  const size_t k0 = std::min(size_t(f), F - 1), k1 = std::min(k0 + 1, F - 1);
  const double u = f - double(k0);
  using Q = std::array<double, 4>;  // x, y, z, w
  using M = std::array<double, 9>;
  auto matrix = [](const Q& q) {
    const double x = q[0], y = q[1], z = q[2], w = q[3];
    return M{1 - 2 * (y * y + z * z), 2 * (x * y - w * z),     2 * (x * z + w * y),
             2 * (x * y + w * z),     1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
             2 * (x * z - w * y),     2 * (y * z + w * x),     1 - 2 * (x * x + y * y)};
  };
  auto mul = [](const Q& a, const Q& b) {  // a ⊗ b
    return Q{a[3] * b[0] + a[0] * b[3] + a[1] * b[2] - a[2] * b[1], a[3] * b[1] - a[0] * b[2] + a[1] * b[3] + a[2] * b[0],
             a[3] * b[2] + a[0] * b[1] - a[1] * b[0] + a[2] * b[3], a[3] * b[3] - a[0] * b[0] - a[1] * b[1] - a[2] * b[2]};
  };
  auto conj = [](const Q& q) { return Q{-q[0], -q[1], -q[2], q[3]}; };
  auto rotate = [&](const Q& q, const double v[3], double out[3]) {
    const M m = matrix(q);
    for (int r = 0; r < 3; ++r) out[r] = m[3 * r] * v[0] + m[3 * r + 1] * v[1] + m[3 * r + 2] * v[2];
  };
  auto nlerp = [](const Q& a, const Q& b, double t) {
    const double d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3], s = d < 0 ? -1.0 : 1.0;
    Q q;
    double n = 0;
    for (int c = 0; c < 4; ++c) q[size_t(c)] = (1 - t) * a[size_t(c)] + t * s * b[size_t(c)], n += q[size_t(c)] * q[size_t(c)];
    for (double& x : q) x /= std::sqrt(n);
    return q;
  };
  auto global_at = [&](size_t k, size_t j, Q& q, double t[3]) {
    for (int c = 0; c < 4; ++c) q[size_t(c)] = rig.rotations[4 * (k * J + j) + size_t(c)];
    for (int c = 0; c < 3; ++c) t[c] = rig.translations[3 * (k * J + j) + size_t(c)];
  };
  auto joint_world = [&](const Q& q, const double t[3], size_t j, double p[3]) {  // R q_j + t
    const double qj[3] = {rig.joints[3 * j], rig.joints[3 * j + 1], rig.joints[3 * j + 2]};
    rotate(q, qj, p);
    for (int c = 0; c < 3; ++c) p[c] += t[c];
  };
  std::vector<Q> g_rot(J);
  std::vector<std::array<double, 3>> g_joint(J);  // each bone's joint point in the world
  std::vector<std::array<double, 12>> out(J);
  for (size_t j = 0; j < J; ++j) {
    Q qa, qb;
    double ta[3], tb[3];
    global_at(k0, j, qa, ta);
    global_at(k1, j, qb, tb);
    Q q;
    double pj[3];
    if (global_blend) {
      q = nlerp(qa, qb, u);
      double t[3];
      for (int c = 0; c < 3; ++c) t[c] = (1 - u) * ta[c] + u * tb[c];
      joint_world(q, t, j, pj);
    } else {
      // Local at both frames, relative to the parent's global transform at the same frame.
      auto local = [&](size_t k, const Q& gq, const double gt[3], Q& lq, double d[3]) {
        double p[3];
        joint_world(gq, gt, j, p);
        const int32_t parent = rig.parents[j];
        if (parent < 0) {
          lq = gq;
          for (int c = 0; c < 3; ++c) d[c] = p[c];
          return;
        }
        Q pq;
        double pt[3], pp[3];
        global_at(k, size_t(parent), pq, pt);
        joint_world(pq, pt, size_t(parent), pp);
        lq = mul(conj(pq), gq);
        const double rel[3] = {p[0] - pp[0], p[1] - pp[1], p[2] - pp[2]};
        rotate(conj(pq), rel, d);
      };
      Q la, lb;
      double da[3], db[3], d[3];
      local(k0, qa, ta, la, da);
      local(k1, qb, tb, lb, db);
      const Q lq = nlerp(la, lb, u);
      for (int c = 0; c < 3; ++c) d[c] = (1 - u) * da[c] + u * db[c];
      const int32_t parent = rig.parents[j];
      if (parent < 0) {
        q = lq;
        for (int c = 0; c < 3; ++c) pj[c] = d[c];
      } else {
        const size_t p = size_t(parent);
        q = mul(g_rot[p], lq);
        double r[3];
        rotate(g_rot[p], d, r);
        for (int c = 0; c < 3; ++c) pj[c] = g_joint[p][size_t(c)] + r[c];
      }
    }
    g_rot[j] = q;
    for (int c = 0; c < 3; ++c) g_joint[j][size_t(c)] = pj[c];
    const M m = matrix(q);
    const double qj[3] = {rig.joints[3 * j], rig.joints[3 * j + 1], rig.joints[3 * j + 2]};
    double rq[3];
    rotate(q, qj, rq);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) out[j][size_t(4 * r + c)] = m[size_t(3 * r + c)];
      out[j][size_t(4 * r + 3)] = pj[r] - rq[r];  // t = G(q_j) - R q_j
    }
  }
  return out;
}

double largest_difference(const std::vector<runtime::Matrix3x4>& palette, const std::vector<std::array<double, 12>>& expected) {
  double d = 0;
  for (size_t j = 0; j < palette.size(); ++j)
    for (int c = 0; c < 12; ++c) d = std::max(d, std::fabs(double(palette[j].m[c]) - expected[j][size_t(c)]));
  return d;
}

}  // namespace

// Between frames the palette is the local nlerp and lerp composed down the hierarchy, for every
// bone at 1e-5, against the independent double-precision evaluation above. The probe that blends
// the global transforms instead differs by far more on this rig, so a player doing that fails.
TEST(Runtime, SamplingBetweenFramesMatchesAnIndependentHierarchyBlend) {
  const MeshAnimation a = test::jointed_tube(5, 12);
  encoder::EncodeOptions o;
  o.bones = 5;
  auto r = encoder::encode(a, o);
  ASSERT_TRUE(r) << r.message();
  const Rig& rig = r->rig;
  const size_t J = rig.bone_count();
  size_t depth = 0;  // the hierarchy must have grandchildren for the composition to matter
  for (size_t j = 0; j < J; ++j) {
    size_t d = 0;
    for (int32_t p = rig.parents[j]; p >= 0; p = rig.parents[size_t(p)]) ++d;
    depth = std::max(depth, d);
  }
  ASSERT_GE(depth, 2u);
  runtime::Player player(rig);
  std::vector<runtime::Matrix3x4> palette(J);
  double probe_gap = 0;
  for (double f : {0.0, 0.25, 1.5, 3.8, 7.125, 10.999, 11.0}) {
    ASSERT_TRUE(player.sample(f / rig.fps, runtime::PlaybackMode::kClamp, palette));
    EXPECT_LE(largest_difference(palette, reference_palette(rig, f)), 1e-5) << "frame position " << f;
    probe_gap = std::max(probe_gap, largest_difference(palette, reference_palette(rig, f, true)));
  }
  std::printf("global-blend probe: off by up to %.4g\n", probe_gap);
  EXPECT_GT(probe_gap, 1e-3);
}

TEST(Runtime, SkinningJobRejectsInconsistentSpans) {
  std::vector<runtime::Matrix3x4> palette(1, runtime::Matrix3x4{{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0}});
  std::vector<float> rest = {1, 2, 3}, w = {1, 0, 0, 0}, out(3);
  std::vector<uint16_t> b = {0, 0, 0, 0};
  runtime::SkinningJob job{palette, rest, b, w, out};
  EXPECT_TRUE(job.Run());
  EXPECT_EQ(out, rest);
  b[0] = 1;  // out of the palette
  EXPECT_FALSE(job.Validate());
  std::vector<float> short_out(2);
  runtime::SkinningJob bad{palette, rest, {}, w, short_out};
  EXPECT_FALSE(bad.Run());
}

TEST(Metrics, KnownOffsetGivesKnownFigures) {
  // Two frames of 4 vertices, every reconstructed vertex off by (0.3, 0.4, 0) = 0.5.
  std::vector<float> rest = {0, 0, 0, 2, 0, 0, 0, 2, 0, 0, 0, 2};  // diagonal 2·sqrt(3)
  ErrorAccumulator acc(4, bounding_box_diagonal(rest));
  std::vector<float> recon = rest;
  for (size_t i = 0; i < 4; ++i) recon[3 * i] += 0.3f, recon[3 * i + 1] += 0.4f;
  acc.add_frame(rest, recon);
  acc.add_frame(rest, recon);
  ErrorMetrics m = acc.result();
  EXPECT_NEAR(m.rms, 0.5, 1e-6);
  EXPECT_NEAR(m.max_err, 0.5, 1e-6);
  // ‖A − A′‖_F = 0.5·sqrt(8); erms = 1000 · that / (sqrt(3·2·4) · 2·sqrt(3)).
  EXPECT_NEAR(m.erms, 1000.0 * 0.5 * std::sqrt(8.0) / (std::sqrt(24.0) * 2 * std::sqrt(3.0)), 1e-3);
  // ‖A − E(A)‖_F: centroid (0.5, 0.5, 0.5); per frame Σ|v − c|² = 0.75 + 3·(2.25+0.25+0.25) = 9.
  EXPECT_NEAR(m.kg, 100.0 * 0.5 * std::sqrt(8.0) / std::sqrt(18.0), 1e-4);
  SizeMetrics s = size_metrics(1000, 10, 100, 50);
  EXPECT_EQ(s.raw_bytes, 12u * 10 * 100 + 12 * 50);
  EXPECT_NEAR(s.ratio, 12.6, 1e-12);
  EXPECT_NEAR(s.bpvf, 8.0, 1e-12);
}

namespace {

// A random skin on a random palette: every vertex with 1 to 4 influences.
struct RandomSkin {
  std::vector<runtime::Matrix3x4> palette;
  std::vector<float> rest, weights;
  std::vector<uint16_t> bones, unorm;
};
RandomSkin random_skin(size_t V, size_t J, uint32_t seed) {
  RandomSkin s;
  uint32_t state = seed;
  auto next = [&] { return (state = state * 1664525u + 1013904223u) >> 8; };
  auto uniform = [&] { return float(next()) / float(1u << 24); };
  for (size_t j = 0; j < J; ++j) {
    float q[4] = {uniform() - 0.5f, uniform() - 0.5f, uniform() - 0.5f, uniform() - 0.5f}, n = 0;
    for (float v : q) n += v * v;
    for (float& v : q) v /= std::sqrt(n);
    const float t[3] = {uniform() * 4 - 2, uniform() * 4 - 2, uniform() * 4 - 2};
    s.palette.push_back(runtime::palette_matrix(q, t));
  }
  s.rest.resize(3 * V), s.weights.resize(4 * V), s.bones.resize(4 * V), s.unorm.resize(4 * V);
  for (size_t i = 0; i < V; ++i) {
    for (int c = 0; c < 3; ++c) s.rest[3 * i + size_t(c)] = uniform() * 2 - 1;
    const int n = 1 + int(next() % 4);
    float sum = 0;
    for (int k = 0; k < 4; ++k) {
      s.bones[4 * i + size_t(k)] = uint16_t(next() % J);
      s.weights[4 * i + size_t(k)] = k < n ? uniform() + 0.01f : 0.0f;
      sum += s.weights[4 * i + size_t(k)];
    }
    for (int k = 0; k < 4; ++k) s.weights[4 * i + size_t(k)] /= sum;
  }
  runtime::weights_to_unorm16(s.weights, s.unorm);
  // The reference reads the very weights the fast path reads.
  for (size_t n = 0; n < s.weights.size(); ++n) s.weights[n] = float(s.unorm[n]) / 65535.0f;
  return s;
}

}  // namespace

TEST(WorkerPool, CoversEveryIndexExactlyOnceAcrossManyBackToBackJobs) {
  // Back-to-back jobs of every size class (the workers are still spinning when the next comes)
  // and jobs after a pause longer than the spin (they have parked).
  for (int threads : {1, 2, 3}) {
    runtime::WorkerPool pool(threads);
    std::vector<std::atomic<int>> hits(70000);
    for (int job = 0; job < 300; ++job) {
      const size_t count = job % 7 == 0 ? 0 : size_t(job * 7919 % 70000) + (job % 3);
      for (size_t n = 0; n < count; ++n) hits[n].store(0, std::memory_order_relaxed);
      pool.run(count, [&](size_t b, size_t e) {
        EXPECT_LT(b, e);
        EXPECT_LE(e, count);
        for (size_t n = b; n < e; ++n) hits[n].fetch_add(1, std::memory_order_relaxed);
      });
      for (size_t n = 0; n < count; ++n) ASSERT_EQ(hits[n].load(), 1) << "index " << n << " of " << count << ", job " << job;
      if (job % 100 == 99) std::this_thread::sleep_for(std::chrono::microseconds(4 * runtime::WorkerPool::kSpinMicroseconds));
    }
  }
}

TEST(FastSkinning, MatchesTheReferenceOnOneAndTwoThreads) {
  // Bone counts on both sides of the AVX-512 loops' table sizes (32 and 64 bones); vertex counts
  // around their 16-vertex blocks, the matrix loop's 4-vertex groups and 64-vertex blocks, and
  // above the 4096 vertices where the pool splits the work.
  for (size_t J : {3u, 30u, 32u, 33u, 64u, 65u, 100u}) {
    for (size_t V : {1u, 3u, 4u, 5u, 7u, 15u, 16u, 17u, 33u, 63u, 64u, 65u, 68u, 131u, 5000u, 20001u}) {
      RandomSkin s = random_skin(V, J, uint32_t(V + 1000 * J));
      for (size_t i = 0; i < V; ++i) {
        uint32_t sum = 0;
        for (int k = 0; k < 4; ++k) sum += s.unorm[4 * i + size_t(k)];
        ASSERT_EQ(sum, 65535u);
      }
      std::vector<float> ref(3 * V), fast(3 * V, -1), scratch(runtime::fast_skinning_scratch_floats(J));
      runtime::SkinningJob reference{s.palette, s.rest, s.bones, s.weights, ref};
      ASSERT_TRUE(reference.Run());
      for (runtime::SkinningIsa isa : {runtime::SkinningIsa::kBest, runtime::SkinningIsa::kAvx512, runtime::SkinningIsa::kAvx2Fma,
                                       runtime::SkinningIsa::kScalar}) {
        if (!runtime::FastSkinningJob::Supports(isa)) {
          if (J == 3 && V == 1)
            std::printf("FastSkinning: this CPU has no %s, not tested\n", isa == runtime::SkinningIsa::kAvx512 ? "AVX-512" : "AVX2/FMA");
          continue;
        }
        for (int threads : {1, 2}) {
          runtime::WorkerPool pool(threads);
          // Every scratch alignment: the job aligns the palette inside it.
          std::vector<float> padded(scratch.size() + 3);
          std::span<float> unaligned(padded.data() + (V % 4), scratch.size());
          std::fill(fast.begin(), fast.end(), -1.0f);
          runtime::FastSkinningJob job{s.palette, s.rest, s.bones, s.unorm, fast, unaligned, &pool};
          job.isa = isa;
          ASSERT_TRUE(job.Run());
          for (size_t n = 0; n < 3 * V; ++n)
            ASSERT_NEAR(fast[n], ref[n], 1e-6 * std::max(1.0f, std::fabs(ref[n])))
                << "coordinate " << n << " of " << V << " vertices, " << J << " bones, " << threads << " threads, "
                << runtime::FastSkinningJob::KernelName(isa, J);
        }
      }
    }
  }
}

// A skin whose bones follow the vertex order, as a mesh ordered for the vertex cache has them:
// vertex i's bones lie near bone i / stride (mod J). Zero-weight influences name far-away bones.
void make_coherent(RandomSkin& s, size_t J, size_t stride) {
  const size_t V = s.rest.size() / 3;
  for (size_t i = 0; i < V; ++i)
    for (size_t k = 0; k < 4; ++k) {
      const size_t n = 4 * i + k;
      s.bones[n] = s.unorm[n] == 0 ? uint16_t((i * 7919 + k) % J) : uint16_t((i / stride + 3 * k) % J);
    }
}

TEST(FastSkinning, PartitionedRunsMatchTheReference) {
  // Coherent skins (runs of hundreds of vertices, with one sixteen-vertex chunk of 64 bones where
  // the palette and mesh allow: a run of its own, on the global indices), a skin whose every chunk
  // uses 64 bones, and random bones (those two give runs too short to use: ignored).
  for (size_t J : {3u, 33u, 64u, 65u, 128u, 129u, 300u}) {
    for (size_t V : {1u, 15u, 16u, 17u, 100u, 1500u, 5000u, 20001u}) {
      for (int kind = 0; kind < 3; ++kind) {
        RandomSkin s = random_skin(V, J, uint32_t(V + 7 * J + 1000 * size_t(kind)));
        if (kind == 0) make_coherent(s, J, 40);
        // One chunk of 16 vertices that needs 64 bones: a run of its own on the global indices.
        const bool wide_chunk = kind == 0 && J >= 64 && V >= 1500;
        if (wide_chunk)
          for (size_t n = 4 * 512; n < 4 * 528; ++n) s.bones[n] = uint16_t(n % 64), s.unorm[n] = n % 4 == 3 ? 16383 : 16384;
        if (kind == 1)
          for (size_t n = 0; n < 4 * V; ++n) s.bones[n] = uint16_t(n % J), s.unorm[n] = n % 4 == 3 ? 16383 : 16384;
        if (kind == 1 || wide_chunk)
          for (size_t n = 0; n < 4 * V; ++n) s.weights[n] = float(s.unorm[n]) / 65535.0f;
        const runtime::SkinPartition p = runtime::partition_skin(s.bones, s.unorm, J);
        ASSERT_EQ(p.vertex_count, V);
        // The runs cover the vertices in order, in whole chunks of 16, each with at most 32 bones
        // that hold every weighted influence.
        size_t next = 0;
        for (const runtime::SkinRun& run : p.runs) {
          ASSERT_EQ(run.first_vertex, next);
          ASSERT_LE(run.bone_count, 32u);
          ASSERT_LE(run.vertex_count, runtime::kMaxSkinRunVertices);
          next += run.vertex_count;
          if (next < V) {
            ASSERT_EQ(run.vertex_count % 16, 0u);
          }
          for (size_t i = run.first_vertex; i < next; ++i)
            for (size_t k = 0; k < 4; ++k) {
              const size_t n = 4 * i + k;
              const uint16_t j = uint16_t(std::min<size_t>(s.bones[n], J - 1));
              if (run.bone_count == 0) {
                ASSERT_EQ(p.local_bones[n], s.bones[n]);
              } else {
                ASSERT_LT(p.local_bones[n], run.bone_count);
                if (s.unorm[n] != 0) {
                  ASSERT_EQ(run.bones[p.local_bones[n]], j) << "vertex " << i;
                }
              }
            }
        }
        ASSERT_EQ(next, V);
        std::vector<float> ref(3 * V), fast(3 * V, -1), scratch(runtime::fast_skinning_scratch_floats(J));
        ASSERT_TRUE((runtime::SkinningJob{s.palette, s.rest, s.bones, s.weights, ref}.Run()));
        for (int threads : {1, 2}) {
          runtime::WorkerPool pool(threads);
          runtime::FastSkinningJob job{s.palette, s.rest, s.bones, s.unorm, fast, scratch, &pool};
          job.partition = &p;
          const bool uses = job.UsesPartition();
          if (runtime::FastSkinningJob::Supports(runtime::SkinningIsa::kAvx512)) {
            // Coherent runs average 40-1024 vertices; random bones give runs of a chunk or two.
            EXPECT_EQ(uses, J > 32 && V >= 64 && kind == 0) << J << " bones, " << V << " vertices, kind " << kind;
          }
          std::fill(fast.begin(), fast.end(), -1.0f);
          ASSERT_TRUE(job.Run());
          for (size_t n = 0; n < 3 * V; ++n)
            ASSERT_NEAR(fast[n], ref[n], 1e-6 * std::max(1.0f, std::fabs(ref[n])))
                << "coordinate " << n << " of " << V << " vertices, " << J << " bones, kind " << kind << ", "
                << runtime::FastSkinningJob::KernelName(job.isa, J, uses);
        }
        size_t wide = 0;
        for (const runtime::SkinRun& run : p.runs) wide += run.bone_count == 0;
        // Every chunk of kind 1 uses min(J, 4 x its vertices) bones; random bones may or may not.
        if (kind != 2) {
          EXPECT_EQ(wide > 0, wide_chunk || (kind == 1 && J > 32 && V >= 9)) << J << " bones, " << V << " vertices, kind " << kind;
        }
      }
    }
  }
}

TEST(FastSkinning, PartitionForAnotherMeshIsRejected) {
  RandomSkin s = random_skin(100, 70, 3);
  make_coherent(s, 70, 40);
  std::vector<float> out(300), scratch(runtime::fast_skinning_scratch_floats(70));
  const runtime::SkinPartition p = runtime::partition_skin(s.bones, s.unorm, 70);
  runtime::FastSkinningJob job{s.palette, s.rest, s.bones, s.unorm, out, scratch};
  job.partition = &p;
  EXPECT_TRUE(job.Validate());
  const runtime::SkinPartition fewer_bones = runtime::partition_skin(s.bones, s.unorm, 69);
  job.partition = &fewer_bones;
  EXPECT_FALSE(job.Run());
  const runtime::SkinPartition fewer_vertices =
      runtime::partition_skin(std::span(s.bones).first(80), std::span(s.unorm).first(80), 70);
  job.partition = &fewer_vertices;
  EXPECT_FALSE(job.Run());
  EXPECT_TRUE(runtime::partition_skin(s.bones, std::span(s.unorm).first(8), 70).runs.empty());
}

TEST(FastSkinning, RejectsBadSpansAndNeverReadsOutsideThePalette) {
  RandomSkin s = random_skin(16, 3, 1);
  std::vector<float> out(3 * 16), scratch(runtime::fast_skinning_scratch_floats(3));
  s.bones[5] = 999;  // clamps to the last bone (ASan would catch a read past the scratch)
  s.bones[62] = 65535;
  runtime::FastSkinningJob job{s.palette, s.rest, s.bones, s.unorm, out, scratch};
  for (runtime::SkinningIsa isa : {runtime::SkinningIsa::kAvx512, runtime::SkinningIsa::kAvx2Fma, runtime::SkinningIsa::kScalar}) {
    job.isa = isa;
    EXPECT_EQ(job.Run(), runtime::FastSkinningJob::Supports(isa)) << runtime::FastSkinningJob::IsaName(isa);
  }
  job.isa = runtime::SkinningIsa::kBest;
  EXPECT_TRUE(job.Run());
  std::vector<float> small_scratch(10);
  runtime::FastSkinningJob bad{s.palette, s.rest, s.bones, s.unorm, out, small_scratch};
  EXPECT_FALSE(bad.Validate());
  EXPECT_FALSE(bad.Run());
  std::vector<float> short_out(5);
  runtime::FastSkinningJob bad2{s.palette, s.rest, s.bones, s.unorm, short_out, scratch};
  EXPECT_FALSE(bad2.Run());
}

namespace {

// The GPU tests need a GL 4.3 driver; llvmpipe provides one on every machine Ossify is built on.
// Where EGL cannot give a context the tests skip with the reason.
#define OSSIFY_REQUIRE_GPU(ctx)                                                            \
  auto ctx##_result = runtime::GpuContext::create();                                       \
  if (!ctx##_result) GTEST_SKIP() << "no GL 4.3 context: " << ctx##_result.message();      \
  runtime::GpuContext& ctx = **ctx##_result

double max_abs_diff(const std::vector<float>& a, const std::vector<float>& b) {
  double m = 0;
  for (size_t n = 0; n < a.size(); ++n) m = std::max(m, double(std::fabs(a[n] - b[n])));
  return m;
}

}  // namespace

TEST(GpuSkinning, ComputeAndVertexShaderPathsMatchTheCpuReference) {
  OSSIFY_REQUIRE_GPU(ctx);
  std::printf("GL_RENDERER %s, GL_VERSION %s, via %s\n", ctx.renderer().c_str(), ctx.version().c_str(), ctx.platform().c_str());
  for (size_t V : {1u, 100u, 70000u}) {
    RandomSkin s = random_skin(V, 300, uint32_t(V + 5));  // 300 bones: past any UBO-sized palette
    std::vector<float> ref(3 * V), gpu(3 * V, -7), vs(3 * V, -7);
    runtime::SkinningJob reference{s.palette, s.rest, s.bones, s.weights, ref};
    ASSERT_TRUE(reference.Run());
    auto skinner = runtime::GpuSkinner::create(ctx, s.rest, s.bones, s.unorm, s.palette.size());
    ASSERT_TRUE(skinner) << skinner.message();
    Status st = skinner->skin(s.palette, gpu);
    ASSERT_TRUE(st) << st.message();
    st = skinner->skin_vertex_shader(s.palette, vs);
    ASSERT_TRUE(st) << st.message();
    const double diag = std::max(1.0, bounding_box_diagonal(ref));  // one vertex has no extent
    EXPECT_LE(max_abs_diff(gpu, ref), 1e-5 * diag) << V << " vertices, compute";
    EXPECT_LE(max_abs_diff(vs, ref), 1e-5 * diag) << V << " vertices, vertex shader";
  }
}

TEST(GpuSkinning, AnUnusablePlatformIsAClearErrorAndTheCpuPathStillWorks) {
  runtime::GpuContextOptions o;
  o.platform = "device";
  o.device_index = 999;
  auto ctx = runtime::GpuContext::create(o);
  ASSERT_FALSE(ctx);
  EXPECT_NE(ctx.message().find("EGL"), std::string::npos) << ctx.message();
  o.platform = "wayland";
  ctx = runtime::GpuContext::create(o);
  ASSERT_FALSE(ctx);
  EXPECT_NE(ctx.message().find("unknown platform"), std::string::npos) << ctx.message();
  RandomSkin s = random_skin(10, 2, 3);
  std::vector<float> out(30);
  runtime::SkinningJob job{s.palette, s.rest, s.bones, s.weights, out};
  EXPECT_TRUE(job.Run());
}

TEST(GpuSkinningData, CesiumManOnTheGpuMatchesTheCpuReference) {
  const std::string path = ::ossify::test::bundled_cesium_man();
  OSSIFY_REQUIRE_GPU(ctx);
  auto a = load_mesh_animation(path);
  ASSERT_TRUE(a) << a.message();
  encoder::EncodeOptions o;
  o.bones = 19;
  auto r = encoder::encode(*a, o);
  ASSERT_TRUE(r) << r.message();
  const Rig& rig = r->rig;
  const size_t V = rig.vertex_count(), J = rig.bone_count();
  std::vector<uint16_t> unorm(4 * V);
  runtime::weights_to_unorm16(rig.skin_weights, unorm);
  std::vector<float> weights(4 * V);
  for (size_t n = 0; n < weights.size(); ++n) weights[n] = float(unorm[n]) / 65535.0f;
  auto skinner = runtime::GpuSkinner::create(ctx, rig.rest_positions, rig.skin_bones, unorm, J);
  ASSERT_TRUE(skinner) << skinner.message();
  runtime::Player player(rig);
  std::vector<runtime::Matrix3x4> palette(J);
  std::vector<float> ref(3 * V), gpu(3 * V), vs(3 * V);
  const double diag = bounding_box_diagonal(rig.rest_positions);
  for (double t : {0.0, 0.37, 1.0, player.duration()}) {
    ASSERT_TRUE(player.sample(t, runtime::PlaybackMode::kClamp, palette));
    runtime::SkinningJob reference{palette, rig.rest_positions, rig.skin_bones, weights, ref};
    ASSERT_TRUE(reference.Run());
    ASSERT_TRUE(skinner->skin(palette, gpu));
    ASSERT_TRUE(skinner->skin_vertex_shader(palette, vs));
    EXPECT_LE(max_abs_diff(gpu, ref), 1e-5 * diag) << "t = " << t;
    EXPECT_LE(max_abs_diff(vs, ref), 1e-5 * diag) << "t = " << t;
  }
}

TEST(GltfExportData, CesiumManExportPlaysWhatTheRuntimePlays) {
  const std::string path = ::ossify::test::bundled_cesium_man();
  auto a = load_mesh_animation(path);
  ASSERT_TRUE(a) << a.message();
  encoder::EncodeOptions o;
  o.bones = 19;
  o.refine_iterations = 10;
  auto r = encoder::encode(*a, o);
  ASSERT_TRUE(r) << r.message();
  auto stored = load_rig(*encode_rig_file(r->rig));  // what a user exports: the .oss file's rig
  ASSERT_TRUE(stored) << stored.message();
  test::ScratchDir dir;
  ASSERT_TRUE(write_gltf(dir / "cesium.glb", *stored));
  GltfBakeOptions bo;
  bo.fps = stored->fps;
  auto baked = bake_gltf(dir / "cesium.glb", bo);
  ASSERT_TRUE(baked) << baked.message();
  ASSERT_EQ(baked->frame_count(), stored->frame_count());
  const size_t V = stored->vertex_count(), J = stored->bone_count();
  std::vector<uint16_t> unorm(4 * V);
  runtime::weights_to_unorm16(stored->skin_weights, unorm);
  std::vector<float> scratch(runtime::fast_skinning_scratch_floats(J)), out(3 * V);
  runtime::Player player(*stored);
  std::vector<runtime::Matrix3x4> palette(J);
  const double diag = bounding_box_diagonal(stored->rest_positions);
  double worst = 0;
  for (size_t k = 0; k < stored->frame_count(); ++k) {
    ASSERT_TRUE(player.sample(double(k) / stored->fps, runtime::PlaybackMode::kClamp, palette));
    ASSERT_TRUE((runtime::FastSkinningJob{palette, stored->rest_positions, stored->skin_bones, unorm, out, scratch}.Run()));
    const auto b = baked->frame(k);
    for (size_t n = 0; n < out.size(); ++n) worst = std::max(worst, double(std::fabs(b[n] - out[n])));
  }
  std::printf("CesiumMan glTF export vs runtime: worst %.3g (diagonal %.3g)\n", worst, diag);
  EXPECT_LE(worst, 1e-5 * diag);
}

TEST(GpuRender, DrawsTheMeshInItsBoneColoursOverTheBackground) {
  OSSIFY_REQUIRE_GPU(ctx);
  const Rig rig = test::chain_rig(24, 2, 3);
  const size_t V = rig.vertex_count();
  std::vector<uint16_t> unorm(4 * V);
  runtime::weights_to_unorm16(rig.skin_weights, unorm);
  auto skinner = runtime::GpuSkinner::create(ctx, rig.rest_positions, rig.skin_bones, unorm, rig.bone_count());
  ASSERT_TRUE(skinner) << skinner.message();
  auto renderer = runtime::GpuRenderer::create(*skinner, rig.triangles, 160, 120);
  ASSERT_TRUE(renderer) << renderer.message();
  // Pure red for bone 0's vertices, pure green for bone 1's.
  std::vector<float> colors(3 * V, 0.0f);
  for (size_t i = 0; i < V; ++i) colors[3 * i + (rig.skin_weights[4 * i] >= 0.5f ? 0 : 1)] = 1.0f;
  ASSERT_TRUE(renderer->set_colors(colors));
  runtime::Player player(rig);
  std::vector<runtime::Matrix3x4> palette(rig.bone_count());
  ASSERT_TRUE(player.sample(0, runtime::PlaybackMode::kClamp, palette));
  std::vector<float> posed(3 * V);
  reconstruct_frame(rig, 0, posed);
  float vp[16];
  runtime::fit_camera(posed, 160.0f / 120.0f, vp);
  ASSERT_TRUE(renderer->clear(0.0f, 0.0f, 1.0f));
  ASSERT_TRUE(renderer->draw_skinned(palette, vp, {0, 0, 160, 120}));
  std::vector<uint8_t> px;
  ASSERT_TRUE(renderer->read_pixels(px));
  ASSERT_EQ(px.size(), 160u * 120u * 4u);
  auto at = [&](int x, int y) { return &px[4 * (size_t(y) * 160 + size_t(x))]; };
  for (auto [x, y] : {std::pair{0, 0}, {159, 0}, {0, 119}, {159, 119}}) {  // the margin is background
    EXPECT_EQ(at(x, y)[0], 0);
    EXPECT_EQ(at(x, y)[2], 255);
  }
  size_t red = 0, green = 0, other = 0;
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 160; ++x) {
      const uint8_t* p = at(x, y);
      if (p[2] == 255 && p[0] == 0 && p[1] == 0) continue;  // background
      if (p[0] > 40 && p[1] < 8 && p[2] < 8) ++red;
      else if (p[1] > 40 && p[0] < 8 && p[2] < 8) ++green;
      else if (p[2] >= 8 || p[0] + p[1] < 40) ++other;  // neither bone colour nor a blend of the two
    }
  EXPECT_GT(red, 200u);
  EXPECT_GT(green, 200u);
  EXPECT_EQ(other, 0u) << "pixels in a colour no vertex has";
}
