// Shared helpers for the test suite: locating data, scratch folders, running the CLI.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "ossify/formats/load_animation.h"

namespace ossify::test {

namespace fs = std::filesystem;

// OSSIFY_DATA_DIR, or ../shared/data beside the checkout.
inline std::string data_dir() {
  const char* env = std::getenv("OSSIFY_DATA_DIR");
  return env && *env ? env : OSSIFY_DEFAULT_DATA_DIR;
}
// Archives are extracted here by the extract_data fixture.
inline std::string extracted_dir() { return OSSIFY_EXTRACTED_DIR; }

// Path to a file or folder under the data dir (`extracted` false) or the extraction (true); empty
// when absent, in which case the caller skips.
inline std::string data_path(const std::string& rel, bool extracted) {
  fs::path p = fs::path(extracted ? extracted_dir() : data_dir()) / rel;
  return fs::exists(p) ? p.string() : std::string();
}

// OSSIFY_REQUIRE_DATA=1 (set by .ci/run, where ../shared is always beside the clone) turns every
// missing-data skip into a failure, so that a test cannot go quiet while CI stays green.
inline bool data_required() {
  const char* v = std::getenv("OSSIFY_REQUIRE_DATA");
  return v && *v && std::string(v) != "0";
}

// The CesiumMan bundled in samples/data (byte for byte ../shared/data's): tests that need it never skip.
inline std::string bundled_cesium_man() { return std::string(OSSIFY_SOURCE_DIR) + "/samples/data/CesiumMan.glb"; }

#define OSSIFY_REQUIRE_DATA(var, rel, extracted)                                                                        \
  const std::string var = ::ossify::test::data_path(rel, extracted);                                                     \
  if (var.empty()) {                                                                                                     \
    const std::string where_ = (extracted) ? ::ossify::test::extracted_dir() : ::ossify::test::data_dir();              \
    if (::ossify::test::data_required())                                                                                 \
      GTEST_FAIL() << "dataset " << (rel) << " not found under " << where_ << " and OSSIFY_REQUIRE_DATA is set";         \
    GTEST_SKIP() << "dataset " << (rel) << " not found under " << where_ << " (set OSSIFY_DATA_DIR to ../shared/data)"; \
  }                                                                                                                      \
  static_assert(true)

// cheburashka.DMAT, libigl's ASCII dense matrix ("cols rows", then column-major values): the true
// skin weights, returned V x B row-major (w[i * B + b]) with B in `bones`. Empty when unreadable
// or when its row count is not `vertices`.
inline std::vector<double> load_cheburashka_weights(const std::string& dir, size_t vertices, size_t& bones) {
  FILE* f = std::fopen((dir + "/cheburashka.DMAT").c_str(), "r");
  bones = 0;
  if (!f) return {};
  size_t cols = 0, rows = 0;
  std::vector<double> w;
  if (std::fscanf(f, "%zu %zu", &cols, &rows) == 2 && rows == vertices && cols > 0 && cols < 1000) {
    w.assign(rows * cols, 0.0);
    for (size_t c = 0; c < cols && !w.empty(); ++c)
      for (size_t r = 0; r < rows; ++r)
        if (std::fscanf(f, "%lf", &w[r * cols + c]) != 1) {
          w.clear();
          break;
        }
  }
  std::fclose(f);
  if (!w.empty()) bones = cols;
  return w;
}

// The true bone transforms of cheburashka pose k (1-based), from poses/cheburashka-KK.Tmat: libigl's
// stacked transposes, a 4 x 3 block [Rᵀ; tᵀ] per bone. Returned as B x 12, row-major [R | t] per
// bone; empty when unreadable or when it holds other than `bones` blocks.
inline std::vector<double> load_cheburashka_pose_transforms(const std::string& dir, size_t pose, size_t bones) {
  char name[64];
  std::snprintf(name, sizeof name, "/poses/cheburashka-%02zu.Tmat", pose);
  FILE* f = std::fopen((dir + name).c_str(), "r");
  if (!f) return {};
  std::vector<double> m(bones * 12);
  for (size_t b = 0; b < bones && !m.empty(); ++b) {
    double block[12];
    for (double& x : block)
      if (std::fscanf(f, "%lf", &x) != 1) {
        m.clear();
        break;
      }
    if (m.empty()) break;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) m[b * 12 + size_t(4 * r + c)] = block[3 * c + r];
      m[b * 12 + size_t(4 * r + 3)] = block[9 + r];
    }
  }
  double extra;
  if (!m.empty() && std::fscanf(f, "%lf", &extra) == 1) m.clear();
  std::fclose(f);
  return m;
}

// The cheburashka ground-truth poses with their rest mesh, from the extracted folder `dir`.
inline Result<MeshAnimation> load_cheburashka(const std::string& dir) {
  LoadOptions lo;
  lo.rest_obj = dir + "/cheburashka.obj";
  return load_mesh_animation(dir + "/poses", lo);
}

// A fresh folder removed at scope exit.
struct ScratchDir {
  fs::path path;
  ScratchDir() {
    std::string tmpl = (fs::temp_directory_path() / "ossify-test-XXXXXX").string();
    path = ::mkdtemp(tmpl.data());
  }
  ~ScratchDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  std::string operator/(const std::string& name) const { return (path / name).string(); }
  size_t file_count() const {
    size_t n = 0;
    for (auto it = fs::recursive_directory_iterator(path); it != fs::recursive_directory_iterator(); ++it) ++n;
    return n;
  }
};

inline void write_text(const std::string& path, const std::string& text) {
  FILE* f = std::fopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr) << path;
  std::fwrite(text.data(), 1, text.size(), f);
  std::fclose(f);
}

inline std::string read_text(const std::string& path) {
  std::string s;
  if (FILE* f = std::fopen(path.c_str(), "rb")) {
    char buf[4096];
    size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) s.append(buf, n);
    std::fclose(f);
  }
  return s;
}

struct CommandResult {
  int exit_code = -1;
  std::string out, err;
};

// Runs the ossify CLI with `args` (already shell-quoted), capturing stdout and stderr.
inline CommandResult run_cli(const std::string& args) {
  ScratchDir io;
  std::string cmd = std::string("'") + OSSIFY_CLI + "' " + args + " >'" + (io / "out") + "' 2>'" + (io / "err") + "' </dev/null";
  int status = std::system(cmd.c_str());
  CommandResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128;
  r.out = read_text(io / "out");
  r.err = read_text(io / "err");
  return r;
}

}  // namespace ossify::test
