// The encoder's parallel loops (private to the encoder). Work is split into parts fixed by the
// count and the thread count alone, so any reduction that the caller does per index stays
// deterministic, whichever thread runs a part.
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

// Runs task(context, p) for every part p in [0, parts): part 0 on the calling thread, the others
// on persistent workers that park between jobs. Spawning a thread per loop cost 63 µs on this
// project's VM, and one horse-gallop encode ran 495 loops. Returns false, having run nothing,
// when the workers are busy (a loop inside a part, or a second thread encoding at the same
// time): the caller then runs the parts on threads of its own.
bool run_on_workers(int parts, void (*task)(void*, int), void* context);

// Runs part(p) for p in [0, parts), part 0 on the calling thread.
template <class Part>
void run_parts(int parts, Part& part) {
  if (parts <= 1) {
    if (parts == 1) part(0);
    return;
  }
  if (run_on_workers(parts, [](void* c, int p) { (*static_cast<Part*>(c))(p); }, &part)) return;
  std::vector<std::thread> pool;
  for (int p = 1; p < parts; ++p) pool.emplace_back([&part, p] { part(p); });
  part(0);
  for (auto& t : pool) t.join();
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
  const size_t per = (count + chunks - 1) / chunks;
  auto part = [&](int c) {
    const size_t b = size_t(c) * per, e = std::min(count, b + per);
    if (b < e) fn(b, e);
  };
  run_parts(int(chunks), part);
}

// Calls fn(index, scratch) for every index in [0, count), handing indices out one at a time
// from a shared counter so uneven work balances. Each thread has its own default-constructed
// Scratch. The result does not depend on the schedule as long as fn writes only its index's output.
template <class Scratch, class Fn>
void parallel_for_dynamic(size_t count, int threads, Fn&& fn) {
  threads = std::min<int>(resolve_threads(threads), int(std::max<size_t>(count, 1)));
  std::atomic<size_t> next{0};
  auto work = [&](int) {
    Scratch scratch;
    for (size_t n; (n = next.fetch_add(1, std::memory_order_relaxed)) < count;) fn(n, scratch);
  };
  run_parts(threads, work);
}

}  // namespace ossify::encoder::detail
