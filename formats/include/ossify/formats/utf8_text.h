// A rig file's names are bytes: nothing makes them UTF-8. The text formats Ossify writes need it
// (glTF's JSON; the Python of the DCC scripts, read as UTF-8), so their writers decode names with
// these and replace what is not UTF-8 rather than fail on it or pass it through.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

namespace ossify {

// The code point that starts at byte `at` of `text` (at < text.size()), advancing `at` past it.
// A byte that starts no valid UTF-8 sequence (a stray continuation byte, a truncated or overlong
// sequence, a surrogate, a value past U+10FFFF) gives U+FFFD and advances one byte.
uint32_t next_code_point(std::string_view text, size_t& at);

// `text` with each such byte replaced by U+FFFD (EF BF BD); valid UTF-8 comes back unchanged.
std::string valid_utf8(std::string_view text);

}  // namespace ossify
