// Persistent worker threads for the runtime's data-parallel jobs. Creating threads per call costs
// milliseconds; waking parked ones costs microseconds. run() allocates nothing.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <mutex>
#include <thread>
#include <vector>

namespace ossify::runtime {

class WorkerPool {
 public:
  // `threads` >= 1 is the total, the calling thread included (threads − 1 workers are started).
  explicit WorkerPool(int threads);
  ~WorkerPool();
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  int threads() const { return int(workers_.size()) + 1; }

  // Splits [0, count) into threads() contiguous chunks and calls fn(begin, end) on each, one on
  // the calling thread; returns when all are done. `fn` must be callable concurrently.
  template <class Fn>
  void run(size_t count, const Fn& fn) {
    dispatch(count, [](const void* f, size_t b, size_t e) { (*static_cast<const Fn*>(f))(b, e); }, &fn);
  }

 private:
  using Task = void (*)(const void*, size_t, size_t);
  void dispatch(size_t count, Task task, const void* context);
  void worker(int index);

  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::condition_variable wake_, done_;
  Task task_ = nullptr;
  const void* context_ = nullptr;
  size_t count_ = 0;
  unsigned generation_ = 0;
  int pending_ = 0;
  bool stop_ = false;
};

}  // namespace ossify::runtime
