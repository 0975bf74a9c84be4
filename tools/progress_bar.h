// Human progress on stderr: a redrawn bar when stderr is a terminal, nothing otherwise (logs and
// CI stay clean, and stdout stays reserved for --json).
#pragma once

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>
#include <string_view>

namespace ossify::cli {

class ProgressBar {
 public:
  explicit ProgressBar(bool quiet = false) : enabled_(!quiet && ::isatty(2)) {}
  ~ProgressBar() { finish(); }

  bool update(std::string_view stage, double fraction) {
    if (!enabled_) return true;
    auto now = std::chrono::steady_clock::now();
    if (stage == stage_ && fraction < 1.0 && now - last_ < std::chrono::milliseconds(50)) return true;
    last_ = now;
    if (stage != stage_ && !stage_.empty()) std::fputc('\n', stderr);
    stage_ = std::string(stage);
    int filled = int(fraction * 30 + 0.5);
    std::fprintf(stderr, "\r%-12s [%.*s%*s] %3d%%", stage_.c_str(), filled, "==============================", 30 - filled, "",
                 int(fraction * 100 + 0.5));
    std::fflush(stderr);
    drawn_ = true;
    return true;
  }
  void finish() {
    if (drawn_) std::fputc('\n', stderr);
    drawn_ = false;
    stage_.clear();
  }

 private:
  bool enabled_;
  bool drawn_ = false;
  std::string stage_;
  std::chrono::steady_clock::time_point last_{};
};

}  // namespace ossify::cli
