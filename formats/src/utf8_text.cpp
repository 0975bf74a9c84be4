#include "ossify/formats/utf8_text.h"

namespace ossify {

uint32_t next_code_point(std::string_view text, size_t& at) {
  constexpr uint32_t kReplacement = 0xFFFD;
  const auto byte = [&](size_t n) { return uint32_t(static_cast<unsigned char>(text[n])); };
  const uint32_t lead = byte(at);
  if (lead < 0x80) return ++at, lead;
  // Sequence length and the smallest code point it may encode (shorter forms are overlong).
  size_t length;
  uint32_t cp, least;
  if ((lead & 0xE0) == 0xC0) length = 2, cp = lead & 0x1F, least = 0x80;
  else if ((lead & 0xF0) == 0xE0) length = 3, cp = lead & 0x0F, least = 0x800;
  else if ((lead & 0xF8) == 0xF0) length = 4, cp = lead & 0x07, least = 0x10000;
  else return ++at, kReplacement;
  if (text.size() - at < length) return ++at, kReplacement;
  for (size_t n = 1; n < length; ++n) {
    const uint32_t c = byte(at + n);
    if ((c & 0xC0) != 0x80) return ++at, kReplacement;
    cp = cp << 6 | (c & 0x3F);
  }
  if (cp < least || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return ++at, kReplacement;
  at += length;
  return cp;
}

std::string valid_utf8(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (size_t at = 0; at < text.size();) {
    const size_t start = at;
    const uint32_t cp = next_code_point(text, at);
    if (cp == 0xFFFD && !(at - start == 3 && text.substr(start, 3) == "\xEF\xBF\xBD"))
      out += "\xEF\xBF\xBD";
    else
      out.append(text.substr(start, at - start));
  }
  return out;
}

}  // namespace ossify
