// libFuzzer target for the whole encoder on small animations decoded from the input: up to 32
// vertices, 40 triangles (repeated and out-of-order corners included) and 6 frames of positions on
// a coarse grid (so coincident vertices, zero-area triangles, parts that never move and
// disconnected pieces are common), with the settings picked from the input too. encode() must
// return a rig that validates and whose metrics are finite, or an Error; anything else aborts.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "ossify/encoder/encode.h"
#include "ossify/formats/rig_file.h"

namespace {

struct Bytes {
  const uint8_t* p;
  size_t n;
  uint8_t next() { return n ? (--n, *p++) : 0; }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  Bytes in{data, size};
  const size_t V = 3 + in.next() % 30, T = 1 + in.next() % 40, F = 1 + in.next() % 6;
  const uint8_t shape = in.next(), settings = in.next(), more = in.next();
  ossify::MeshAnimation a;
  a.name = "fuzz";
  for (size_t n = 0; n < 3 * V; ++n) a.rest.push_back(float(int8_t(in.next())) / 16.0f);
  for (size_t n = 0; n < 3 * T; ++n) a.triangles.push_back(uint32_t(in.next() % V));
  // Frames: the rest pose moved by a per-frame offset and, where the input says, per-vertex steps.
  for (size_t k = 0; k < F; ++k)
    for (size_t n = 0; n < 3 * V; ++n) {
      float x = a.rest[n] + float(k) * float(shape % 5) * 0.1f;
      if (shape & 0x80) x += float(int8_t(in.next())) / 64.0f;
      a.frames.push_back(x);
    }
  ossify::encoder::EncodeOptions o;
  o.threads = 1;  // the result does not depend on it, and thread start-up under ASan costs most of a run
  if (settings & 1)
    o.tolerance = 0.5 + double(settings >> 4), o.max_bones = 8;
  else
    o.bones = 1 + (settings >> 4) % 10;
  o.max_influences = 1 + (settings >> 1) % 4;
  o.enforce_locality = !(settings & 8);
  o.refine_iterations = (more & 2) ? 0 : 8;
  o.reseed_rounds = (more >> 2) & 1;
  o.polish_iterations = (more & 8) ? 0 : 4;
  o.polish_extrapolate = !(more & 128);
  o.attach_joints = (more & 16) != 0;
  o.restart_idle_bones = !(more & 32);
  o.stop_after_clustering = (more & 64) != 0;
  auto r = ossify::encoder::encode(a, o);
  if (!r) return 0;
  if (!ossify::validate_rig(r->rig)) std::abort();
  const ossify::ErrorMetrics& m = r->metrics;
  if (!std::isfinite(m.rms) || !std::isfinite(m.erms) || !std::isfinite(m.kg) || !std::isfinite(m.max_err)) std::abort();
  return 0;
}
