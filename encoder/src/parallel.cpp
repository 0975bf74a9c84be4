#include "parallel.h"

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <mutex>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define OSSIFY_PAUSE() _mm_pause()
#else
#define OSSIFY_PAUSE() std::this_thread::yield()
#endif

namespace ossify::encoder::detail {
namespace {

// After a job a worker polls this long for the next one before it parks: the loops of a
// refinement iteration come tens of microseconds apart, and waking a parked thread costs about
// as much in a VM.
constexpr auto kSpin = std::chrono::microseconds(50);

class Workers {
 public:
  ~Workers() {
    {
      std::lock_guard lock(mutex_);
      stop_ = true;
    }
    wake_.notify_all();
    for (auto& t : threads_) t.join();
  }

  bool run(int parts, void (*task)(void*, int), void* context) {
    if (busy_.exchange(true, std::memory_order_acquire)) return false;
    {
      std::lock_guard lock(mutex_);
      // A new worker starts from the generation before this job's, so that it takes this job.
      const uint64_t before = generation_.load(std::memory_order_relaxed);
      while (int(threads_.size()) < parts - 1) {
        const int index = int(threads_.size()) + 1;
        threads_.emplace_back([this, index, before] { work(index, before); });
      }
      task_ = task, context_ = context, parts_ = parts;
      pending_ = parts - 1;
      generation_.fetch_add(1, std::memory_order_release);
    }
    wake_.notify_all();
    std::exception_ptr failure;
    try {
      task(context, 0);
    } catch (...) {
      failure = std::current_exception();  // the workers still hold the job: wait for them first
    }
    {
      std::unique_lock lock(mutex_);
      done_.wait(lock, [&] { return pending_ == 0; });
    }
    busy_.store(false, std::memory_order_release);
    if (failure) std::rethrow_exception(failure);
    return true;
  }

 private:
  void work(int index, uint64_t seen) {
    for (;;) {
      const auto until = std::chrono::steady_clock::now() + kSpin;
      while (generation_.load(std::memory_order_acquire) == seen && std::chrono::steady_clock::now() < until)
        for (int k = 0; k < 64; ++k) OSSIFY_PAUSE();
      std::unique_lock lock(mutex_);
      wake_.wait(lock, [&] { return stop_ || generation_.load(std::memory_order_relaxed) != seen; });
      if (stop_) return;
      seen = generation_.load(std::memory_order_relaxed);
      if (index >= parts_) continue;  // a job of fewer parts than there are workers
      void (*task)(void*, int) = task_;
      void* context = context_;
      lock.unlock();
      task(context, index);  // an exception here ends the process, as it did on a thread of its own
      lock.lock();
      if (--pending_ == 0) done_.notify_one();
    }
  }

  std::mutex mutex_;
  std::condition_variable wake_, done_;
  std::vector<std::thread> threads_;
  std::atomic<bool> busy_{false};
  std::atomic<uint64_t> generation_{0};
  // The current job, written under mutex_ before generation_ moves.
  void (*task_)(void*, int) = nullptr;
  void* context_ = nullptr;
  int parts_ = 0, pending_ = 0;
  bool stop_ = false;
};

}  // namespace

bool run_on_workers(int parts, void (*task)(void*, int), void* context) {
  static Workers workers;
  return workers.run(parts, task, context);
}

}  // namespace ossify::encoder::detail
