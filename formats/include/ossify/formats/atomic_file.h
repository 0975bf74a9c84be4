// Output files appear whole or not at all: every writer of Ossify goes through these helpers.
#pragma once

#include <cstdint>
#include <span>
#include <string>

#include "ossify/formats/result.h"

namespace ossify {

// Writes `bytes` to a temporary file beside `path`, syncs it to disk (fsync), then renames it over
// `path`. On any failure the temporary is removed and `path` is left as it was.
Status write_file_atomic(const std::string& path, std::span<const uint8_t> bytes);
Status write_file_atomic(const std::string& path, std::string_view text);

// Reads a whole file. The error names the file.
Result<std::string> read_file(const std::string& path);

}  // namespace ossify
