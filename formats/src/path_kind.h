// What a path names, by its extension: shared by the readers' dispatch. Private to ossify_io.
#pragma once

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <string>

namespace ossify::detail {

// The extension of `path`, lower case, with its dot (".glb"); empty when it has none.
inline std::string lower_extension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  return ext;
}

inline bool is_gltf_path(const std::string& path) {
  const std::string ext = lower_extension(path);
  return ext == ".gltf" || ext == ".glb";
}

}  // namespace ossify::detail
