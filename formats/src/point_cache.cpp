#include "ossify/formats/point_cache.h"

#include <cmath>
#include <cstring>
#include <filesystem>

#include "byte_io.h"
#include "ossify/formats/atomic_file.h"
#include "ossify/formats/obj_mesh.h"

namespace ossify {

using detail::append_f32;
using detail::append_u32;
using detail::load_f32;
using detail::load_u32;

namespace {

Result<ObjMesh> read_rest(const std::string& cache, const std::string& rest_obj, size_t points) {
  if (rest_obj.empty()) return Error{cache + ": a point cache holds no triangles; give the rest mesh with --rest REST.obj"};
  auto mesh = read_obj(rest_obj, true);
  if (!mesh) return mesh.error();
  if (mesh->positions.size() / 3 != points)
    return Error{rest_obj + ": has " + std::to_string(mesh->positions.size() / 3) + " vertices but " + cache +
                 " has " + std::to_string(points) + " points"};
  if (mesh->triangles.empty()) return Error{rest_obj + ": no faces"};
  return mesh;
}

template <bool BigEndian>
Status read_positions(const unsigned char* p, size_t count, std::vector<float>& out, const std::string& path) {
  out.resize(count);
  for (size_t n = 0; n < count; ++n) {
    out[n] = load_f32<BigEndian>(p + 4 * n);
    if (!std::isfinite(out[n]))
      return Error{path + ": coordinate " + std::to_string(n) + " (frame " + std::to_string(n / 3) +
                   " of the stream) is NaN or Inf"};
  }
  return {};
}

std::string stem_of(const std::string& path) { return std::filesystem::path(path).stem().string(); }

}  // namespace

Result<MeshAnimation> read_pc2(const std::string& path, const std::string& rest_obj, float fps) {
  auto data = read_file(path);
  if (!data) return data.error();
  const auto* p = reinterpret_cast<const unsigned char*>(data->data());
  if (data->size() < 32) return Error{path + ": truncated PC2 header (" + std::to_string(data->size()) + " bytes, need 32)"};
  if (std::memcmp(p, "POINTCACHE2\0", 12) != 0) return Error{path + ": not a PC2 file (missing POINTCACHE2 signature)"};
  uint32_t version = load_u32<false>(p + 12);
  if (version != 1) return Error{path + ": unsupported PC2 version " + std::to_string(version) + " (expected 1)"};
  uint64_t points = load_u32<false>(p + 16);
  uint64_t samples = load_u32<false>(p + 28);
  if (int32_t(points) <= 0 || int32_t(samples) <= 0)
    return Error{path + ": PC2 header has " + std::to_string(int32_t(points)) + " points and " +
                 std::to_string(int32_t(samples)) + " samples"};
  uint64_t expected = 32 + 12 * points * samples;
  if (data->size() != expected)
    return Error{path + ": PC2 size is " + std::to_string(data->size()) + " bytes but the header (" +
                 std::to_string(points) + " points x " + std::to_string(samples) + " samples) needs " +
                 std::to_string(expected)};
  auto mesh = read_rest(path, rest_obj, points);
  if (!mesh) return mesh.error();
  MeshAnimation anim;
  Status s = read_positions<false>(p + 32, size_t(3 * points * samples), anim.frames, path);
  if (!s) return Error{s.message()};
  anim.source = obj_source_link(*mesh, rest_obj);
  anim.rest = std::move(mesh->positions);
  anim.triangles = std::move(mesh->triangles);
  anim.rest_is_separate = true;
  anim.fps = fps;
  anim.name = stem_of(path);
  return anim;
}

Status write_pc2(const MeshAnimation& animation, const std::string& path) {
  std::string out;
  out.reserve(32 + animation.frames.size() * 4);
  out.append("POINTCACHE2\0", 12);
  append_u32<false>(out, 1);
  append_u32<false>(out, uint32_t(animation.vertex_count()));
  append_f32<false>(out, 0.0f);  // start frame
  append_f32<false>(out, 1.0f);  // sample rate: one sample per frame
  append_u32<false>(out, uint32_t(animation.frame_count()));
  for (float f : animation.frames) append_f32<false>(out, f);
  return write_file_atomic(path, out);
}

Result<MeshAnimation> read_mdd(const std::string& path, const std::string& rest_obj, float fps) {
  auto data = read_file(path);
  if (!data) return data.error();
  const auto* p = reinterpret_cast<const unsigned char*>(data->data());
  if (data->size() < 8) return Error{path + ": truncated MDD header (" + std::to_string(data->size()) + " bytes, need 8)"};
  int32_t frames = int32_t(load_u32<true>(p));
  int32_t points = int32_t(load_u32<true>(p + 4));
  if (frames <= 0 || points <= 0)
    return Error{path + ": MDD header has " + std::to_string(frames) + " frames and " + std::to_string(points) +
                 " points (is it little-endian or not an MDD?)"};
  const uint64_t F = uint64_t(frames), P = uint64_t(points);
  const uint64_t plain = 8 + 4 * F + 12 * P * F;
  const uint64_t with_rest = plain + 12 * P;  // Blender's exporter: an extra leading rest block
  if (data->size() != plain && data->size() != with_rest)
    return Error{path + ": MDD size is " + std::to_string(data->size()) + " bytes but the header (" +
                 std::to_string(F) + " frames x " + std::to_string(P) + " points) needs " + std::to_string(plain) +
                 " (or " + std::to_string(with_rest) + " with a rest block)"};
  auto mesh = read_rest(path, rest_obj, P);
  if (!mesh) return mesh.error();
  MeshAnimation anim;
  anim.source = obj_source_link(*mesh, rest_obj);
  const unsigned char* body = p + 8 + 4 * F;
  if (data->size() == with_rest) {
    Status s = read_positions<true>(body, size_t(3 * P), anim.rest, path);
    if (!s) return Error{s.message()};
    body += 12 * P;
  } else {
    anim.rest = std::move(mesh->positions);
  }
  Status s = read_positions<true>(body, size_t(3 * P * F), anim.frames, path);
  if (!s) return Error{s.message()};
  // The time stamps give the rate when they are evenly spaced; otherwise keep the caller's.
  anim.fps = fps;
  if (F >= 2) {
    float t0 = load_f32<true>(p + 8), t1 = load_f32<true>(p + 12);
    float tl = load_f32<true>(p + 8 + 4 * (F - 1));
    float step = t1 - t0;
    if (std::isfinite(step) && step > 0 && std::fabs((tl - t0) - step * float(F - 1)) < 1e-3f * step * float(F))
      anim.fps = 1.0f / step;
  }
  anim.triangles = std::move(mesh->triangles);
  anim.rest_is_separate = true;
  anim.name = stem_of(path);
  return anim;
}

Status write_mdd(const MeshAnimation& animation, const std::string& path) {
  std::string out;
  const size_t F = animation.frame_count();
  out.reserve(8 + 4 * F + animation.frames.size() * 4);
  append_u32<true>(out, uint32_t(F));
  append_u32<true>(out, uint32_t(animation.vertex_count()));
  for (size_t k = 0; k < F; ++k) append_f32<true>(out, float(double(k) / animation.fps));
  for (float f : animation.frames) append_f32<true>(out, f);
  return write_file_atomic(path, out);
}

}  // namespace ossify
