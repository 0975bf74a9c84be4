#include "ossify/formats/obj_sequence.h"

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <thread>

#include <unistd.h>
#include <cctype>

#include "ossify/formats/atomic_file.h"
#include "ossify/formats/obj_mesh.h"

namespace fs = std::filesystem;

namespace ossify {

namespace {

bool is_reference_name(const std::string& stem) {
  static const std::string suffix = "reference";
  return stem.size() >= suffix.size() && stem.compare(stem.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// The last run of digits in a file stem ("horse-gallop-07" -> 7); files without one sort last.
std::optional<unsigned long long> frame_number(const std::string& stem) {
  size_t e = stem.find_last_of("0123456789");
  if (e == std::string::npos) return std::nullopt;
  size_t b = e;
  while (b > 0 && std::isdigit(static_cast<unsigned char>(stem[b - 1]))) --b;
  std::string digits = stem.substr(b, e - b + 1);
  if (digits.size() > 18) digits = digits.substr(digits.size() - 18);
  return std::stoull(digits);
}

// Returns an empty string when `mesh` has the same vertex count and faces as `first`.
std::string compare_topology(const ObjMesh& first, const std::string& first_name, const ObjMesh& mesh,
                             const std::string& name) {
  if (mesh.positions.size() != first.positions.size())
    return name + ": has " + std::to_string(mesh.positions.size() / 3) + " vertices but " + first_name +
           " has " + std::to_string(first.positions.size() / 3);
  size_t n = std::min(mesh.triangles.size(), first.triangles.size()) / 3;
  for (size_t t = 0; t < n; ++t) {
    if (std::equal(&mesh.triangles[3 * t], &mesh.triangles[3 * t] + 3, &first.triangles[3 * t])) continue;
    char buf[256];
    std::snprintf(buf, sizeof buf, ":%u: face %zu is (%u %u %u) but in %s it is (%u %u %u)",
                  mesh.triangle_lines[t], t + 1, mesh.triangles[3 * t] + 1, mesh.triangles[3 * t + 1] + 1,
                  mesh.triangles[3 * t + 2] + 1, first_name.c_str(), first.triangles[3 * t] + 1,
                  first.triangles[3 * t + 1] + 1, first.triangles[3 * t + 2] + 1);
    return name + buf;
  }
  if (mesh.triangles.size() != first.triangles.size())
    return name + ": has " + std::to_string(mesh.triangles.size() / 3) + " triangles but " + first_name +
           " has " + std::to_string(first.triangles.size() / 3);
  return {};
}

}  // namespace

Result<MeshAnimation> read_obj_sequence(const std::string& dir, const ProgressFn& progress) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return Error{dir + ": not a folder"};
  struct Entry {
    std::string path, stem;
    std::optional<unsigned long long> number;
  };
  std::vector<Entry> frames;
  std::optional<std::string> reference;
  for (const auto& de : fs::directory_iterator(dir, ec)) {
    if (!de.is_regular_file(ec)) continue;
    fs::path p = de.path();
    std::string ext = p.extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char ch) { return char(std::tolower(ch)); });
    if (ext != ".obj") continue;
    std::string stem = p.stem().string();
    if (is_reference_name(stem)) {
      if (reference) return Error{dir + ": more than one reference mesh (" + *reference + ", " + p.string() + ")"};
      reference = p.string();
      continue;
    }
    frames.push_back({p.string(), stem, frame_number(stem)});
  }
  if (ec) return Error{dir + ": cannot list folder: " + ec.message()};
  if (frames.empty()) return Error{dir + ": no .obj frames in folder"};
  std::sort(frames.begin(), frames.end(), [](const Entry& a, const Entry& b) {
    if (a.number.has_value() != b.number.has_value()) return a.number.has_value();
    if (a.number && *a.number != *b.number) return *a.number < *b.number;
    return a.stem < b.stem;
  });

  // Parse every file on all cores; slot 0 holds the reference when there is one.
  std::vector<std::string> paths;
  if (reference) paths.push_back(*reference);
  for (auto& f : frames) paths.push_back(f.path);
  std::vector<std::optional<Result<ObjMesh>>> parsed(paths.size());
  std::atomic<size_t> next{0}, done{0};
  std::atomic<bool> cancelled{false};
  auto worker = [&] {
    for (size_t n; (n = next.fetch_add(1)) < paths.size() && !cancelled.load();) {
      parsed[n].emplace(read_obj(paths[n], n == 0));
      done.fetch_add(1);
    }
  };
  unsigned threads = std::max(1u, std::min<unsigned>(std::thread::hardware_concurrency(), unsigned(paths.size())));
  std::vector<std::thread> pool;
  for (unsigned t = 1; t < threads; ++t) pool.emplace_back(worker);
  if (progress) {
    // The calling thread reports progress while it parses its share, one file at a time.
    for (size_t n; (n = next.fetch_add(1)) < paths.size() && !cancelled.load();) {
      parsed[n].emplace(read_obj(paths[n], n == 0));
      done.fetch_add(1);
      if (!progress("load", double(done.load()) / double(paths.size()))) cancelled = true;
    }
  } else {
    worker();
  }
  for (auto& t : pool) t.join();
  if (cancelled) return Error{dir + ": loading cancelled"};

  for (size_t n = 0; n < parsed.size(); ++n)
    if (!parsed[n]->ok()) return parsed[n]->error();

  const ObjMesh& first = parsed[0]->value();
  for (size_t n = 1; n < parsed.size(); ++n) {
    std::string diff = compare_topology(first, paths[0], parsed[n]->value(), paths[n]);
    if (!diff.empty()) return Error{diff};
  }
  if (first.triangles.empty()) return Error{paths[0] + ": no faces"};

  MeshAnimation anim;
  const size_t first_frame = reference ? 1 : 0;
  const size_t v3 = first.positions.size();
  anim.rest = first.positions;
  anim.triangles = first.triangles;
  anim.rest_is_separate = reference.has_value();
  anim.frames.resize((paths.size() - first_frame) * v3);
  for (size_t n = first_frame; n < paths.size(); ++n)
    std::copy(parsed[n]->value().positions.begin(), parsed[n]->value().positions.end(),
              anim.frames.begin() + (n - first_frame) * v3);
  anim.name = fs::path(dir).filename().string();
  if (anim.name.empty()) anim.name = fs::path(dir).parent_path().filename().string();
  anim.source = obj_source_link(first, paths[0]);
  return anim;
}

Status write_obj_sequence(const MeshAnimation& animation, const std::string& dir, const std::string& prefix) {
  std::error_code ec;
  fs::path target(dir);
  if (target.filename().empty()) target = target.parent_path();
  if (fs::exists(target, ec) && !fs::is_directory(target, ec)) return Error{dir + ": exists and is not a folder"};
  // Build the whole sequence in a sibling folder, then move the files in: an interrupted write
  // leaves no partial frame set in the target.
  fs::path staging = target;
  staging += ".tmp-" + std::to_string(::getpid());
  fs::remove_all(staging, ec);
  fs::create_directories(staging, ec);
  if (ec) return Error{dir + ": cannot create folder: " + ec.message()};
  auto fail = [&](const std::string& why) -> Status {
    std::error_code ignore;
    fs::remove_all(staging, ignore);
    return Error{why};
  };
  std::vector<std::string> names;
  char buf[64];
  for (size_t k = 0; k < animation.frame_count(); ++k) {
    std::snprintf(buf, sizeof buf, "-%04zu.obj", k + 1);
    names.push_back(prefix + buf);
    Status s = write_file_atomic((staging / names.back()).string(), format_obj(animation.frame(k), animation.triangles));
    if (!s) return fail(s.message());
  }
  if (animation.rest_is_separate) {
    names.push_back(prefix + "-reference.obj");
    Status s = write_file_atomic((staging / names.back()).string(), format_obj(animation.rest, animation.triangles));
    if (!s) return fail(s.message());
  }
  fs::create_directories(target, ec);
  if (ec) return fail(dir + ": cannot create folder: " + ec.message());
  for (const auto& n : names) {
    fs::rename(staging / n, target / n, ec);
    if (ec) return fail((target / n).string() + ": cannot move into place: " + ec.message());
  }
  fs::remove_all(staging, ec);
  return {};
}

}  // namespace ossify
