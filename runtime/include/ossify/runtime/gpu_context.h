// A headless OpenGL 4.3 core context on EGL: no window, no display server. EGL and GL are loaded
// at run time (dlopen), so a machine without them gets an Error value and the CPU path still works.
#pragma once

#include <memory>
#include <string>

#include "ossify/formats/result.h"

namespace ossify::runtime {

namespace detail {
struct GlApi;
}

struct GpuContextOptions {
  // "auto": an NVIDIA EGL device when there is one, else any EGL device that gives GL 4.3 (Mesa's
  // llvmpipe, for one), else the surfaceless platform. "device": EGL devices only.
  // "surfaceless": EGL_MESA_platform_surfaceless only.
  std::string platform = "auto";
  // With "device" or "auto": use only this device (index into eglQueryDevicesEXT); -1 tries each.
  int device_index = -1;
};

class GpuContext {
 public:
  // Creates the context and makes it current on the calling thread. Errors say which EGL step
  // failed on which platform, for example "EGL: no EGL library (libEGL.so.1: cannot open ...)".
  static Result<std::unique_ptr<GpuContext>> create(const GpuContextOptions& options = {});
  ~GpuContext();
  GpuContext(const GpuContext&) = delete;
  GpuContext& operator=(const GpuContext&) = delete;

  const std::string& renderer() const { return renderer_; }  // GL_RENDERER, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)"
  const std::string& version() const { return version_; }    // GL_VERSION
  const std::string& platform() const { return platform_; }  // how it was made, e.g. "EGL device 1 (software)"

  // Makes the context current on the calling thread; false on failure.
  bool make_current();

  const detail::GlApi& gl() const { return *gl_; }

 private:
  GpuContext() = default;
  std::unique_ptr<detail::GlApi> gl_;
  void* display_ = nullptr;
  void* context_ = nullptr;
  std::string renderer_, version_, platform_;
};

}  // namespace ossify::runtime
