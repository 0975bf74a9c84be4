// A static-partition parallel for, private to the encoder. Work is split into contiguous chunks in
// index order, so any reduction that the caller does per index stays deterministic.
#pragma once

#include <algorithm>
#include <atomic>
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

// Calls fn(index, scratch) for every index in [0, count), handing indices out one at a time
// from a shared counter so uneven work balances. Each thread has its own default-constructed
// Scratch. The result does not depend on the schedule as long as fn writes only its index's output.
template <class Scratch, class Fn>
void parallel_for_dynamic(size_t count, int threads, Fn&& fn) {
  threads = std::min<int>(resolve_threads(threads), int(std::max<size_t>(count, 1)));
  std::atomic<size_t> next{0};
  auto work = [&] {
    Scratch scratch;
    for (size_t n; (n = next.fetch_add(1, std::memory_order_relaxed)) < count;) fn(n, scratch);
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
}

}  // namespace ossify::encoder::detail
