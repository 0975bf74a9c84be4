// libFuzzer target for the mesh-animation readers: OBJ, PC2, MDD, .glb, .gltf, and FBX and Collada
// through assimp. The first byte
// picks the reader (low six bits), whether to weld (0x80) and, for OBJ, a sequence of two frames
// (0x40); the rest is the file, written to a scratch folder so that the readers run exactly as the
// CLI calls them (extension dispatch included). A point cache holds no triangles, so its input
// carries the rest OBJ first, and a two-frame sequence its first frame: a little-endian u16
// length, then that many bytes of OBJ text, then the cache or the second frame. Every reader must
// return a consistent MeshAnimation or an Error; anything else (a crash, a sanitizer report, an
// inconsistent animation) aborts.
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "ossify/formats/atomic_file.h"
#include "ossify/formats/load_animation.h"

namespace {

const std::string& scratch_dir() {
  static const std::string dir = [] {
    const char* base = std::getenv("TMPDIR");
    std::string d = std::string(base && *base ? base : "/tmp") + "/ossify-fuzz-readers-" + std::to_string(getpid());
    std::filesystem::create_directories(d);
    return d;
  }();
  return dir;
}

bool put(const std::string& path, const uint8_t* data, size_t size) {
  return bool(ossify::write_file_atomic(path, std::span<const uint8_t>(data, size)));
}

// What every loaded animation promises its users.
void check(const ossify::MeshAnimation& a) {
  const size_t V = a.vertex_count(), F = a.frame_count();
  if (V == 0 || F == 0 || a.rest.size() != 3 * V || a.frames.size() != 3 * V * F || a.triangles.empty() ||
      a.triangles.size() % 3 != 0)
    std::abort();
  for (uint32_t t : a.triangles)
    if (t >= V) std::abort();
  for (float x : a.rest)
    if (!std::isfinite(x)) std::abort();
  for (float x : a.frames)
    if (!std::isfinite(x)) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const uint8_t selector = data[0];
  ++data, --size;
  static const char* const kExtensions[] = {".obj", ".pc2", ".mdd", ".glb", ".gltf", ".fbx", ".dae"};
  const size_t format = (selector & 0x3f) % 7;
  ossify::LoadOptions options;
  options.weld = (selector & 0x80) != 0;
  const std::string& dir = scratch_dir();
  // The first of two files: a point cache's rest OBJ, or a sequence's first frame.
  auto split_off = [&](const std::string& path) {
    if (size < 2) return false;
    const size_t first_size = std::min<size_t>(size - 2, size_t(data[0]) | size_t(data[1]) << 8);
    if (!put(path, data + 2, first_size)) return false;
    data += 2 + first_size, size -= 2 + first_size;
    return true;
  };
  std::string input;
  if (format == 0) {
    // A folder of one or two frames: the OBJ reader, then the sequence's checks.
    input = dir + "/sequence";
    std::filesystem::remove_all(input);
    std::filesystem::create_directories(input);
    const bool two = (selector & 0x40) != 0;
    if (two && !split_off(input + "/frame-1.obj")) return 0;
    if (!put(input + (two ? "/frame-2.obj" : "/frame-1.obj"), data, size)) return 0;
  } else {
    if (format == 1 || format == 2) {
      options.rest_obj = dir + "/rest.obj";
      if (!split_off(options.rest_obj)) return 0;
    }
    input = dir + "/input" + kExtensions[format];
    if (!put(input, data, size)) return 0;
  }
  auto a = ossify::load_mesh_animation(input, options);
  if (a) check(*a);
  return 0;
}
