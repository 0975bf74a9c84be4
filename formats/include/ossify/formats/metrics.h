// Reconstruction error metrics, exactly as defined in docs/DESIGN.md §4. Shared by the encoder
// (which reports them after fitting) and the runtime (which measures the skinned output), so both
// report the same numbers by construction.
#pragma once

#include <cstddef>
#include <span>

namespace ossify {

struct ErrorMetrics {
  double rms = 0;      // sqrt(Σ ‖v − v′‖² / (F·V)), scene units
  double erms = 0;     // 1000 · ‖A − A′‖_F / (sqrt(3·F·V) · d), d = rest bounding-box diagonal
  double kg = 0;       // 100 · ‖A − A′‖_F / ‖A − E(A)‖_F (Karni–Gotsman)
  double max_err = 0;  // max ‖v − v′‖, scene units
  size_t frames = 0;   // F, the frames measured
};

// Accumulates the metrics frame by frame, in double, so that callers can skin one frame at a time.
class ErrorAccumulator {
 public:
  // `rest_diagonal` is d: the bounding-box diagonal of the rest mesh.
  ErrorAccumulator(size_t vertex_count, double rest_diagonal) : V_(vertex_count), diag_(rest_diagonal) {}

  // Adds one frame: `input` and `reconstructed` are V x 3 positions of the same frame.
  void add_frame(std::span<const float> input, std::span<const float> reconstructed);

  ErrorMetrics result() const;

  // The erms result() would give over `frame_count` frames if the frames not added yet fitted
  // exactly: never above the erms over all of them, in the same arithmetic (each frame only adds
  // to the sum), and equal to it once they are all in.
  double erms_lower_bound(size_t frame_count) const;

 private:
  size_t V_;
  double diag_;
  size_t frames_ = 0;
  double sq_err_ = 0, sq_dev_ = 0, max_sq_ = 0;
};

// Storage figures of DESIGN.md §4: raw_bytes = 12·F·V + 12·T, ratio = raw / file, bpvf = 8·file / (V·F).
struct SizeMetrics {
  size_t file_bytes = 0, raw_bytes = 0;
  double ratio = 0, bpvf = 0;
};
SizeMetrics size_metrics(size_t file_bytes, size_t frames, size_t vertices, size_t triangles);

}  // namespace ossify
