#include "available_memory.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <optional>
#include <sstream>
#include <vector>

namespace ossify::encoder::detail {

namespace {

std::string read_text(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

// A whole non-negative number from a control-group file; none for "max", a missing file, or text.
std::optional<unsigned long long> read_number(const std::string& path) {
  const std::string text = read_text(path);
  unsigned long long v = 0;
  char extra = 0;
  if (std::sscanf(text.c_str(), "%llu %c", &v, &extra) != 1) return std::nullopt;
  return v;
}

// The group's path and its ancestors, deepest first: /a/b, /a, "".
std::vector<std::string> with_ancestors(std::string path) {
  while (!path.empty() && path.back() == '/') path.pop_back();
  std::vector<std::string> out;
  for (;;) {
    out.push_back(path);
    if (path.empty()) break;
    path.erase(path.rfind('/') == std::string::npos ? 0 : path.rfind('/'));
  }
  return out;
}

}  // namespace

size_t available_memory_bytes(const std::string& meminfo, const std::string& self_cgroup, const std::string& cgroup_root) {
  unsigned long long best = 0;
  bool known = false;
  auto lower = [&](unsigned long long v) { best = known ? std::min(best, v) : v, known = true; };
  {
    std::istringstream lines(meminfo);
    for (std::string line; std::getline(lines, line);) {
      unsigned long long kb = 0;
      if (std::sscanf(line.c_str(), "MemAvailable: %llu kB", &kb) == 1) lower(kb * 1024);
    }
  }
  std::istringstream lines(self_cgroup);
  for (std::string line; std::getline(lines, line);) {
    // "hierarchy-id:controllers:path"
    const size_t a = line.find(':'), b = a == std::string::npos ? a : line.find(':', a + 1);
    if (b == std::string::npos) continue;
    const std::string controllers = line.substr(a + 1, b - a - 1), path = line.substr(b + 1);
    const bool v2 = line.compare(0, a, "0") == 0 && controllers.empty();
    bool v1_memory = false;
    std::istringstream names(controllers);
    for (std::string name; std::getline(names, name, ',');) v1_memory |= name == "memory";
    if (!v2 && !v1_memory) continue;
    for (const std::string& group : with_ancestors(path)) {
      const std::string dir = cgroup_root + (v2 ? "" : "/memory") + group + "/";
      const auto limit = read_number(dir + (v2 ? "memory.max" : "memory.limit_in_bytes"));
      const auto used = read_number(dir + (v2 ? "memory.current" : "memory.usage_in_bytes"));
      // v1 writes "no limit" as a huge number near 2^63: no machine has that much.
      if (!limit || *limit >= (1ULL << 60)) continue;
      // Without the usage, the limit itself; over it, 1 byte: full, yet known.
      lower(!used ? *limit : *used < *limit ? *limit - *used : 1);
    }
  }
  return known ? size_t(best) : 0;
}

size_t available_memory_bytes() {
  size_t bytes = available_memory_bytes(read_text("/proc/meminfo"), read_text("/proc/self/cgroup"), "/sys/fs/cgroup");
  if (bytes > 0) return bytes;
  const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGESIZE);
  return pages > 0 && page > 0 ? size_t(pages) * size_t(page) : 0;
}

}  // namespace ossify::encoder::detail
