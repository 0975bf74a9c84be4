#include "ossify/formats/metrics.h"

#include <algorithm>
#include <cmath>

namespace ossify {

void ErrorAccumulator::add_frame(std::span<const float> input, std::span<const float> recon) {
  double c[3] = {0, 0, 0};
  for (size_t i = 0; i < V_; ++i)
    for (int d = 0; d < 3; ++d) c[d] += input[3 * i + size_t(d)];
  for (double& x : c) x /= double(std::max<size_t>(V_, 1));
  for (size_t i = 0; i < V_; ++i) {
    double e2 = 0;
    for (int d = 0; d < 3; ++d) {
      const double in = input[3 * i + size_t(d)];
      const double diff = in - double(recon[3 * i + size_t(d)]);
      e2 += diff * diff;
      sq_dev_ += (in - c[d]) * (in - c[d]);
    }
    sq_err_ += e2;
    max_sq_ = std::max(max_sq_, e2);
  }
  ++frames_;
}

ErrorMetrics ErrorAccumulator::result() const {
  ErrorMetrics m;
  m.frames = frames_;
  const double n = double(frames_) * double(V_);
  if (n == 0) return m;
  const double fro = std::sqrt(sq_err_);
  m.rms = std::sqrt(sq_err_ / n);
  m.erms = diag_ > 0 ? 1000.0 * fro / (std::sqrt(3.0 * n) * diag_) : 0.0;
  m.kg = sq_dev_ > 0 ? 100.0 * fro / std::sqrt(sq_dev_) : 0.0;
  m.max_err = std::sqrt(max_sq_);
  return m;
}

double ErrorAccumulator::erms_lower_bound(size_t frame_count) const {
  const double n = double(frame_count) * double(V_);
  if (n == 0 || !(diag_ > 0)) return 0.0;
  return 1000.0 * std::sqrt(sq_err_) / (std::sqrt(3.0 * n) * diag_);
}

SizeMetrics size_metrics(size_t file_bytes, size_t frames, size_t vertices, size_t triangles) {
  SizeMetrics s;
  s.file_bytes = file_bytes;
  s.raw_bytes = 12 * frames * vertices + 12 * triangles;
  s.ratio = file_bytes ? double(s.raw_bytes) / double(file_bytes) : 0.0;
  s.bpvf = (vertices > 0 && frames > 0) ? 8.0 * double(file_bytes) / (double(vertices) * double(frames)) : 0.0;
  return s;
}

}  // namespace ossify
