// A static-partition parallel for, private to the encoder. Work is split into contiguous chunks in
// index order, so any reduction that the caller does per index stays deterministic.
#pragma once

#include <algorithm>
#include <cstddef>
#include <thread>
#include <vector>

namespace ossify::encoder::detail {

inline int resolve_threads(int requested) {
  if (requested > 0) return requested;
  return std::max(1, int(std::thread::hardware_concurrency()));
}

// Calls fn(begin, end) on disjoint chunks covering [0, count). Small counts run inline.
template <class Fn>
void parallel_for(size_t count, int threads, Fn&& fn, size_t min_chunk = 64) {
  threads = resolve_threads(threads);
  size_t chunks = std::min<size_t>(size_t(threads), (count + min_chunk - 1) / std::max<size_t>(min_chunk, 1));
  if (chunks <= 1) {
    if (count) fn(size_t(0), count);
    return;
  }
  std::vector<std::thread> pool;
  size_t per = (count + chunks - 1) / chunks;
  for (size_t c = 1; c < chunks; ++c) {
    size_t b = c * per, e = std::min(count, b + per);
    if (b < e) pool.emplace_back([&fn, b, e] { fn(b, e); });
  }
  fn(size_t(0), std::min(count, per));
  for (auto& t : pool) t.join();
}

}  // namespace ossify::encoder::detail
