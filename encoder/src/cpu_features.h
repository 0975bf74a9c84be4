// What the CPU running the encoder offers, asked once (private to the encoder).
#pragma once

namespace ossify::encoder::detail {

// Whether this CPU and OS run AVX2: the encoder's vector loops check it before they run.
inline bool cpu_has_avx2() {
#if defined(__x86_64__) || defined(__i386__)
  static const bool yes = __builtin_cpu_supports("avx2");
  return yes;
#else
  return false;
#endif
}

}  // namespace ossify::encoder::detail
