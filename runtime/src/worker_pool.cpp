#include "ossify/runtime/worker_pool.h"

#include <algorithm>
#include <chrono>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define OSSIFY_PAUSE() _mm_pause()
#else
#define OSSIFY_PAUSE() std::this_thread::yield()
#endif

namespace ossify::runtime {
namespace {

// Polls `ready` for up to WorkerPool::kSpinMicroseconds; true when it became true.
template <class Ready>
bool spin_until(const Ready& ready) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::microseconds(WorkerPool::kSpinMicroseconds);
  for (;;) {
    for (int k = 0; k < 64; ++k) {
      if (ready()) return true;
      OSSIFY_PAUSE();
    }
    if (std::chrono::steady_clock::now() >= deadline) return ready();
  }
}

}  // namespace

WorkerPool::WorkerPool(int threads) {
  for (int t = 1; t < threads; ++t) workers_.emplace_back([this] { worker(); });
}

WorkerPool::~WorkerPool() {
  {
    std::lock_guard lock(mutex_);
    stop_.store(true);
  }
  wake_.notify_all();
  for (auto& w : workers_) w.join();
}

void WorkerPool::take_chunks() {
  for (;;) {
    const size_t b = next_.fetch_add(grain_, std::memory_order_relaxed);
    if (b >= count_) return;
    task_(context_, b, std::min(count_, b + grain_));
  }
}

void WorkerPool::dispatch(size_t count, Task task, const void* context) {
  const int parts = threads();
  if (parts == 1) {
    if (count > 0) task(context, 0, count);
    return;
  }
  {
    std::lock_guard lock(mutex_);
    task_ = task, context_ = context, count_ = count;
    grain_ = std::max<size_t>(64, (count / (8 * size_t(parts)) + 63) / 64 * 64);
    next_.store(0, std::memory_order_relaxed);
    pending_.store(parts - 1, std::memory_order_relaxed);
    generation_.fetch_add(1, std::memory_order_release);
  }
  wake_.notify_all();
  take_chunks();
  // Every worker must have left the job before the next one may overwrite it.
  auto finished = [&] { return pending_.load(std::memory_order_acquire) == 0; };
  if (!spin_until(finished)) {
    std::unique_lock lock(mutex_);
    done_.wait(lock, finished);
  }
}

void WorkerPool::worker() {
  unsigned seen = 0;
  for (;;) {
    auto ready = [&] { return stop_.load(std::memory_order_relaxed) || generation_.load(std::memory_order_acquire) != seen; };
    if (!spin_until(ready)) {
      std::unique_lock lock(mutex_);
      wake_.wait(lock, ready);
    }
    if (stop_.load()) return;
    seen = generation_.load(std::memory_order_acquire);
    take_chunks();
    if (pending_.fetch_sub(1, std::memory_order_acq_rel) == 1) {
      std::lock_guard lock(mutex_);
      done_.notify_one();
    }
  }
}

}  // namespace ossify::runtime
