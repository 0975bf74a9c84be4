#include "ossify/runtime/worker_pool.h"

namespace ossify::runtime {
namespace {
void chunk(size_t count, int parts, int index, size_t& begin, size_t& end) {
  begin = count * size_t(index) / size_t(parts);
  end = count * size_t(index + 1) / size_t(parts);
}
}  // namespace

WorkerPool::WorkerPool(int threads) {
  for (int t = 1; t < threads; ++t) workers_.emplace_back([this, t] { worker(t); });
}

WorkerPool::~WorkerPool() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  for (auto& w : workers_) w.join();
}

void WorkerPool::dispatch(size_t count, Task task, const void* context) {
  const int parts = threads();
  if (parts > 1) {
    std::lock_guard lock(mutex_);
    task_ = task, context_ = context, count_ = count;
    pending_ = parts - 1;
    ++generation_;
  }
  wake_.notify_all();
  size_t b, e;
  chunk(count, parts, 0, b, e);
  task(context, b, e);
  if (parts > 1) {
    std::unique_lock lock(mutex_);
    done_.wait(lock, [&] { return pending_ == 0; });
  }
}

void WorkerPool::worker(int index) {
  unsigned seen = 0;
  for (;;) {
    Task task;
    const void* context;
    size_t count;
    {
      std::unique_lock lock(mutex_);
      wake_.wait(lock, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation_;
      task = task_, context = context_, count = count_;
    }
    size_t b, e;
    chunk(count, threads(), index, b, e);
    task(context, b, e);
    {
      std::lock_guard lock(mutex_);
      if (--pending_ == 0) done_.notify_one();
    }
  }
}

}  // namespace ossify::runtime
