// A hand-written glTF for the animation samplers: one triangle on one node whose translation and
// rotation channels use STEP, LINEAR or CUBICSPLINE over irregular key times, with the buffer
// embedded as a data URI so that the text is the whole file (the fuzzer's seeds use it too).
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

namespace ossify::test {

struct SampledTriangle {
  std::string interpolation;       // "STEP", "LINEAR" or "CUBICSPLINE"
  std::vector<float> positions;    // 3 x 3, the triangle at rest (node space)
  std::vector<float> times;        // keys
  // Per key: the translation (3) and rotation (x, y, z, w); with CUBICSPLINE each key holds
  // in-tangent, value, out-tangent in that order (glTF 2.0 §3.11.2.4).
  std::vector<float> translations, rotations;
  std::string gltf;                // the file's text
};

inline std::string base64(const std::vector<uint8_t>& bytes) {
  static const char* abc = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  for (size_t i = 0; i < bytes.size(); i += 3) {
    const uint32_t n = uint32_t(bytes[i]) << 16 | (i + 1 < bytes.size() ? uint32_t(bytes[i + 1]) << 8 : 0) |
                       (i + 2 < bytes.size() ? uint32_t(bytes[i + 2]) : 0);
    out += abc[n >> 18 & 63];
    out += abc[n >> 12 & 63];
    out += i + 1 < bytes.size() ? abc[n >> 6 & 63] : '=';
    out += i + 2 < bytes.size() ? abc[n & 63] : '=';
  }
  return out;
}

inline SampledTriangle sampled_triangle(const std::string& interpolation) {
  SampledTriangle s;
  s.interpolation = interpolation;
  s.positions = {0, 0, 0, 1, 0, 0, 0, 1, 0.5f};
  s.times = {0.0f, 0.4f, 1.0f, 1.7f};
  const bool cubic = interpolation == "CUBICSPLINE";
  for (size_t k = 0; k < s.times.size(); ++k) {
    const float x = float(k);
    const float t[3] = {0.5f * x, std::sin(x), 0.25f * x * x};
    // A rotation about a tilted axis by 0.35 k radians: consecutive keys 0.35 rad apart.
    const float half = 0.175f * x, ax[3] = {0.267261f, 0.534522f, 0.801784f};
    const float q[4] = {ax[0] * std::sin(half), ax[1] * std::sin(half), ax[2] * std::sin(half), std::cos(half)};
    if (cubic)  // in-tangent
      for (int c = 0; c < 3; ++c) s.translations.push_back(0.3f * float(c + 1) - 0.2f * x);
    s.translations.insert(s.translations.end(), t, t + 3);
    if (cubic)  // out-tangent
      for (int c = 0; c < 3; ++c) s.translations.push_back(-0.1f * float(c) + 0.4f * x);
    if (cubic)
      for (int c = 0; c < 4; ++c) s.rotations.push_back(0.05f * float(c) - 0.02f * x);
    s.rotations.insert(s.rotations.end(), q, q + 4);
    if (cubic)
      for (int c = 0; c < 4; ++c) s.rotations.push_back(0.03f * x - 0.01f * float(c));
  }
  std::vector<float> all = s.positions;
  all.insert(all.end(), s.times.begin(), s.times.end());
  all.insert(all.end(), s.translations.begin(), s.translations.end());
  all.insert(all.end(), s.rotations.begin(), s.rotations.end());
  std::vector<uint8_t> bytes(all.size() * 4);
  std::memcpy(bytes.data(), all.data(), bytes.size());
  const size_t p = 36, t = 4 * s.times.size(), tr = 4 * s.translations.size(), ro = 4 * s.rotations.size();
  const std::string n = std::to_string(s.times.size()), per = std::to_string(s.times.size() * (cubic ? 3 : 1));
  s.gltf = R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],
 "meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],
 "buffers":[{"byteLength":)" + std::to_string(bytes.size()) + R"(,"uri":"data:application/octet-stream;base64,)" + base64(bytes) + R"("}],
 "bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":36},{"buffer":0,"byteOffset":36,"byteLength":)" + std::to_string(t) + R"(},
  {"buffer":0,"byteOffset":)" + std::to_string(p + t) + R"(,"byteLength":)" + std::to_string(tr) + R"(},
  {"buffer":0,"byteOffset":)" + std::to_string(p + t + tr) + R"(,"byteLength":)" + std::to_string(ro) + R"(}],
 "accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0.5]},
  {"bufferView":1,"componentType":5126,"count":)" + n + R"(,"type":"SCALAR","min":[0],"max":[1.7]},
  {"bufferView":2,"componentType":5126,"count":)" + per + R"(,"type":"VEC3"},
  {"bufferView":3,"componentType":5126,"count":)" + per + R"(,"type":"VEC4"}],
 "animations":[{"samplers":[{"input":1,"output":2,"interpolation":")" + interpolation + R"("},
  {"input":1,"output":3,"interpolation":")" + interpolation + R"("}],
  "channels":[{"sampler":0,"target":{"node":0,"path":"translation"}},{"sampler":1,"target":{"node":0,"path":"rotation"}}]}]})";
  return s;
}

}  // namespace ossify::test
