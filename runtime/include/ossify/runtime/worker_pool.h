// Persistent worker threads for the runtime's data-parallel jobs. Creating threads per call costs
// milliseconds; waking parked ones costs tens of microseconds in a VM, so after a job a worker
// spins for a short while (kSpinMicroseconds) before parking: the back-to-back jobs of a frame
// (one per skinned mesh) find it awake. run() allocates nothing.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <mutex>
#include <thread>
#include <vector>

namespace ossify::runtime {

class WorkerPool {
 public:
  // How long an idle worker polls for the next job before it sleeps on a condition variable.
  static constexpr int kSpinMicroseconds = 50;

  // `threads` >= 1 is the total, the calling thread included (threads − 1 workers are started).
  explicit WorkerPool(int threads);
  ~WorkerPool();
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  int threads() const { return int(workers_.size()) + 1; }

  // Calls fn(begin, end) over disjoint ranges that cover [0, count) exactly, from the calling
  // thread and the workers at once, and returns when all are done. Ranges are taken in chunks of
  // about count / (8 · threads()), rounded up to a multiple of 64, so a worker that wakes late
  // takes fewer of them instead of holding everyone up. `fn` must be callable concurrently. One
  // run() at a time: the pool is not for several calling threads at once.
  template <class Fn>
  void run(size_t count, const Fn& fn) {
    dispatch(count, [](const void* f, size_t b, size_t e) { (*static_cast<const Fn*>(f))(b, e); }, &fn);
  }

 private:
  using Task = void (*)(const void*, size_t, size_t);
  void dispatch(size_t count, Task task, const void* context);
  void take_chunks();
  void worker();

  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::condition_variable wake_, done_;
  // The current job: written under mutex_ before generation_ is bumped, read after it is seen.
  Task task_ = nullptr;
  const void* context_ = nullptr;
  size_t count_ = 0, grain_ = 1;
  std::atomic<size_t> next_{0};  // start of the next untaken chunk
  std::atomic<unsigned> generation_{0};
  std::atomic<int> pending_{0};  // workers still inside the current job
  std::atomic<bool> stop_{false};
};

}  // namespace ossify::runtime
