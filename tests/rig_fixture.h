// Small, deterministic rigs for the rig-file tests, built by hand so that their bytes do not
// depend on the encoder.
#pragma once

#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>
#include <vector>

#include "ossify/formats/rig.h"
#include "ossify/formats/rig_pose.h"

namespace ossify::test {

// A bent strip of 2·n vertices around a chain of `bones` bones, animated over `frames` frames by
// rotating each bone about its joint. Weights blend the two bones nearest each vertex.
inline Rig chain_rig(int n = 12, int bones = 4, int frames = 6) {
  Rig rig;
  const float len = 1.0f / float(n - 1);
  for (int i = 0; i < n; ++i)
    for (int side = 0; side < 2; ++side) {
      rig.rest_positions.insert(rig.rest_positions.end(), {float(i) * len, side ? 0.05f : -0.05f, 0.01f * float(i % 3)});
    }
  for (int i = 0; i + 1 < n; ++i) {
    const uint32_t a = uint32_t(2 * i), b = a + 1, c = a + 2, d = a + 3;
    rig.triangles.insert(rig.triangles.end(), {a, c, b, b, c, d});
  }
  for (int j = 0; j < bones; ++j) {
    rig.parents.push_back(j - 1);
    rig.joints.insert(rig.joints.end(), {float(j) / float(bones), 0.0f, 0.0f});
    rig.bone_names.push_back("bone_" + std::to_string(j));
  }
  const size_t V = rig.vertex_count();
  rig.skin_bones.assign(4 * V, 0);
  rig.skin_weights.assign(4 * V, 0.0f);
  for (size_t v = 0; v < V; ++v) {
    const float x = rig.rest_positions[3 * v] * float(bones) - 0.5f;
    const int j0 = std::clamp(int(std::floor(x)), 0, bones - 1), j1 = std::min(j0 + 1, bones - 1);
    const float t = std::clamp(x - float(j0), 0.0f, 1.0f);
    rig.skin_bones[4 * v] = uint16_t(j0);
    rig.skin_bones[4 * v + 1] = uint16_t(j1);
    rig.skin_weights[4 * v] = j0 == j1 ? 1.0f : 1.0f - t;
    rig.skin_weights[4 * v + 1] = j0 == j1 ? 0.0f : t;
  }
  // Local rotations about z, composed down the chain into the global tracks.
  std::vector<float> l_rot(4 * size_t(bones)), l_trans(3 * size_t(bones)), g_rot(4 * size_t(bones)), g_trans(3 * size_t(bones));
  for (int k = 0; k < frames; ++k) {
    for (int j = 0; j < bones; ++j) {
      const float angle = 0.3f * std::sin(0.7f * float(k) + float(j));
      l_rot[4 * size_t(j)] = 0, l_rot[4 * size_t(j) + 1] = 0;
      l_rot[4 * size_t(j) + 2] = std::sin(angle / 2), l_rot[4 * size_t(j) + 3] = std::cos(angle / 2);
      for (int c = 0; c < 3; ++c)
        l_trans[3 * size_t(j) + size_t(c)] =
            j == 0 ? (c == 1 ? 0.02f * float(k) : 0.0f) : rig.joints[3 * size_t(j) + size_t(c)] - rig.joints[3 * size_t(j - 1) + size_t(c)];
    }
    local_to_global<float>(rig.parents, rig.joints, l_rot, l_trans, g_rot, g_trans);
    rig.rotations.insert(rig.rotations.end(), g_rot.begin(), g_rot.end());
    rig.translations.insert(rig.translations.end(), g_trans.begin(), g_trans.end());
  }
  rig.fps = 24.0f;
  rig.source_name = "chain";
  rig.encoder_settings = "hand-built test rig";
  return rig;
}

// chain_rig as a glTF exporter would split it, in a scrambled vertex order: the rung at the
// middle is split at a seam (its two vertices duplicated, same positions and skins, the
// triangles past the seam using the copies), one more duplicate of a seam vertex carries another
// skin and no triangle, one vertex is used by no triangle, and the vertex numbers are permuted.
// Exercises the version-6 twins, skin copies and renumbering.
inline Rig seamed_rig(int n = 8, int bones = 3, int frames = 3) {
  const Rig chain = chain_rig(n, bones, frames);
  Rig rig = chain;
  const uint32_t V0 = uint32_t(chain.vertex_count()), m = uint32_t(n / 2);
  auto duplicate = [&](uint32_t v) {
    rig.rest_positions.insert(rig.rest_positions.end(), &chain.rest_positions[3 * v], &chain.rest_positions[3 * v + 3]);
    rig.skin_bones.insert(rig.skin_bones.end(), &chain.skin_bones[4 * v], &chain.skin_bones[4 * v + 4]);
    rig.skin_weights.insert(rig.skin_weights.end(), &chain.skin_weights[4 * v], &chain.skin_weights[4 * v + 4]);
  };
  duplicate(2 * m), duplicate(2 * m + 1);  // V0, V0 + 1: the seam's copies
  for (size_t t = 6 * m; t < rig.triangles.size(); ++t)  // segments m and on: the far side
    if (rig.triangles[t] == 2 * m || rig.triangles[t] == 2 * m + 1) rig.triangles[t] = V0 + (rig.triangles[t] - 2 * m);
  duplicate(2 * m + 1);  // V0 + 2: a twin with its own skin
  rig.skin_bones[4 * size_t(V0 + 2)] = uint16_t(bones - 1);
  rig.skin_bones[4 * size_t(V0 + 2) + 1] = 0;
  rig.skin_weights[4 * size_t(V0 + 2)] = 1.0f;
  rig.skin_weights[4 * size_t(V0 + 2) + 1] = 0.0f;
  rig.rest_positions.insert(rig.rest_positions.end(), {0.5f, 0.3f, 0.2f});  // V0 + 3: in no triangle
  rig.skin_bones.insert(rig.skin_bones.end(), {0, 0, 0, 0});
  rig.skin_weights.insert(rig.skin_weights.end(), {1.0f, 0.0f, 0.0f, 0.0f});
  // Scramble: new number of v is (7 v + 3) mod V, a permutation when 7 does not divide V.
  const uint32_t V = V0 + 4;
  uint32_t mult = 7;
  while (std::gcd(mult, V) != 1) mult += 2;
  auto to = [&](uint32_t v) { return (mult * v + 3) % V; };
  Rig out = rig;
  for (uint32_t v = 0; v < V; ++v) {
    std::copy_n(&rig.rest_positions[3 * v], 3, &out.rest_positions[3 * to(v)]);
    std::copy_n(&rig.skin_bones[4 * v], 4, &out.skin_bones[4 * to(v)]);
    std::copy_n(&rig.skin_weights[4 * v], 4, &out.skin_weights[4 * to(v)]);
  }
  for (uint32_t& v : out.triangles) v = to(v);
  out.source_name = "seamed chain";
  // A source of two primitives whose second repeats two vertices that were welded away.
  out.source.path = "/models/seamed chain.glb";
  out.source.file_bytes = 1234;
  out.source.file_crc32 = 0xc0ffee;
  out.source.parts = {{2, 0, 0, V}, {2, 0, 1, 2}};
  for (uint32_t v = 0; v < V; ++v) out.source.vertices.push_back(v);
  out.source.vertices.insert(out.source.vertices.end(), {to(2 * m), to(V0)});
  return out;
}

// chain_rig(n, bones, frames) twice over as one character: clip "wave" (the chain's own motion)
// then clip "bend" (every local rotation doubled), each `frames` long, at 24 and 30 fps.
inline Rig two_clip_rig(int n = 12, int bones = 4, int frames = 6) {
  Rig rig = chain_rig(n, bones, frames);
  const size_t J = rig.bone_count();
  std::vector<float> l_rot(4 * J), l_trans(3 * J), g_rot(4 * J), g_trans(3 * J);
  for (int k = 0; k < frames; ++k) {
    for (size_t j = 0; j < J; ++j) {
      const float angle = 0.6f * std::sin(0.7f * float(k) + float(j));
      l_rot[4 * j] = 0, l_rot[4 * j + 1] = 0, l_rot[4 * j + 2] = std::sin(angle / 2), l_rot[4 * j + 3] = std::cos(angle / 2);
      for (int c = 0; c < 3; ++c)
        l_trans[3 * j + size_t(c)] = j == 0 ? (c == 1 ? 0.02f * float(k) : 0.0f) : rig.joints[3 * j + size_t(c)] - rig.joints[3 * (j - 1) + size_t(c)];
    }
    local_to_global<float>(rig.parents, rig.joints, l_rot, l_trans, g_rot, g_trans);
    rig.rotations.insert(rig.rotations.end(), g_rot.begin(), g_rot.end());
    rig.translations.insert(rig.translations.end(), g_trans.begin(), g_trans.end());
  }
  rig.clips = {Clip{"wave", 24.0f, 0, size_t(frames)}, Clip{"bend", 30.0f, size_t(frames), size_t(frames)}};
  rig.fps = 24.0f;
  rig.source_name = "two clips";
  return rig;
}

}  // namespace ossify::test
