#include "ossify/runtime/gpu_context.h"

#include <dlfcn.h>

#include <cstring>
#include <mutex>
#include <vector>

#include "gl_api.h"

namespace ossify::runtime {
namespace detail {

const GlApi* load_egl(std::string& error) {
  static GlApi api;
  static std::string load_error;
  static std::once_flag once;
  std::call_once(once, [] {
    void* lib = dlopen("libEGL.so.1", RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
      const char* e = dlerror();
      load_error = std::string("no EGL library (") + (e ? e : "libEGL.so.1") + ")";
      return;
    }
    api.eglGetProcAddress = reinterpret_cast<PFNEGLGETPROCADDRESSPROC>(dlsym(lib, "eglGetProcAddress"));
#define OSSIFY_LOAD(type, name)                            \
  api.name = reinterpret_cast<type>(dlsym(lib, #name));    \
  if (!api.name) {                                         \
    load_error = "libEGL.so.1 lacks " #name;               \
    return;                                                \
  }
    if (!api.eglGetProcAddress) {
      load_error = "libEGL.so.1 lacks eglGetProcAddress";
      return;
    }
    OSSIFY_EGL_FUNCTIONS(OSSIFY_LOAD)
#undef OSSIFY_LOAD
#define OSSIFY_LOAD_EXT(type, name) api.name = reinterpret_cast<type>(api.eglGetProcAddress(#name));
    OSSIFY_EGL_EXT_FUNCTIONS(OSSIFY_LOAD_EXT)
#undef OSSIFY_LOAD_EXT
  });
  if (!load_error.empty()) {
    error = load_error;
    return nullptr;
  }
  return &api;
}

bool load_gl(GlApi& api, std::string& error) {
#define OSSIFY_LOAD_GL(type, name)                                        \
  api.name = reinterpret_cast<type>(api.eglGetProcAddress(#name));        \
  if (!api.name) {                                                        \
    error = "the GL driver lacks " #name;                                 \
    return false;                                                         \
  }
  OSSIFY_GL_FUNCTIONS(OSSIFY_LOAD_GL)
#undef OSSIFY_LOAD_GL
  return true;
}

}  // namespace detail

namespace {

const char* egl_error_name(EGLint e) {
  switch (e) {
    case EGL_SUCCESS: return "EGL_SUCCESS";
    case EGL_NOT_INITIALIZED: return "EGL_NOT_INITIALIZED";
    case EGL_BAD_ACCESS: return "EGL_BAD_ACCESS";
    case EGL_BAD_ALLOC: return "EGL_BAD_ALLOC";
    case EGL_BAD_ATTRIBUTE: return "EGL_BAD_ATTRIBUTE";
    case EGL_BAD_CONFIG: return "EGL_BAD_CONFIG";
    case EGL_BAD_CONTEXT: return "EGL_BAD_CONTEXT";
    case EGL_BAD_DISPLAY: return "EGL_BAD_DISPLAY";
    case EGL_BAD_MATCH: return "EGL_BAD_MATCH";
    case EGL_BAD_PARAMETER: return "EGL_BAD_PARAMETER";
    default: return "an EGL error";
  }
}

struct Candidate {
  EGLenum platform;
  void* native;
  std::string label;
};

}  // namespace

Result<std::unique_ptr<GpuContext>> GpuContext::create(const GpuContextOptions& options) {
  if (options.platform != "auto" && options.platform != "device" && options.platform != "surfaceless")
    return Error{"EGL: unknown platform '" + options.platform + "' (use auto, device or surfaceless)"};
  std::string error;
  const detail::GlApi* egl = detail::load_egl(error);
  if (!egl) return Error{"EGL: " + error};
  if (!egl->eglGetPlatformDisplayEXT) return Error{"EGL: the EGL library has no eglGetPlatformDisplayEXT (EGL_EXT_platform_base)"};
  const char* client = egl->eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  const std::string client_ext = client ? client : "";

  std::vector<Candidate> candidates;
  if (options.platform != "surfaceless") {
    if (client_ext.find("EGL_EXT_platform_device") == std::string::npos || !egl->eglQueryDevicesEXT) {
      if (options.platform == "device") return Error{"EGL: the platform 'device' is unavailable (no EGL_EXT_platform_device)"};
    } else {
      EGLDeviceEXT devices[16];
      EGLint count = 0;
      if (!egl->eglQueryDevicesEXT(16, devices, &count)) count = 0;
      if (options.device_index >= count)
        return Error{"EGL: no device " + std::to_string(options.device_index) + " (found " + std::to_string(count) + ")"};
      std::vector<Candidate> nvidia, others;
      for (EGLint d = 0; d < count; ++d) {
        if (options.device_index >= 0 && d != options.device_index) continue;
        const char* ext = egl->eglQueryDeviceStringEXT ? egl->eglQueryDeviceStringEXT(devices[d], EGL_EXTENSIONS) : nullptr;
        const std::string e = ext ? ext : "";
        const bool is_nvidia = e.find("EGL_NV_device_cuda") != std::string::npos;
        const bool is_software = e.find("EGL_MESA_device_software") != std::string::npos;
        Candidate c{EGL_PLATFORM_DEVICE_EXT, devices[d],
                    "EGL device " + std::to_string(d) + (is_nvidia ? " (NVIDIA)" : is_software ? " (software)" : "")};
        (is_nvidia ? nvidia : others).push_back(c);
      }
      candidates.insert(candidates.end(), nvidia.begin(), nvidia.end());
      candidates.insert(candidates.end(), others.begin(), others.end());
      if (options.platform == "device" && candidates.empty()) return Error{"EGL: the platform 'device' has no devices"};
    }
  }
  if (options.platform != "device" && client_ext.find("EGL_MESA_platform_surfaceless") != std::string::npos)
    candidates.push_back({EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, "EGL surfaceless"});
  if (candidates.empty()) return Error{"EGL: no usable platform (neither EGL devices nor EGL_MESA_platform_surfaceless)"};

  std::string failures;
  for (const Candidate& c : candidates) {
    auto fail = [&](const char* step) {
      failures += (failures.empty() ? "" : "; ") + c.label + ": " + step + " failed (" + egl_error_name(egl->eglGetError()) + ")";
    };
    EGLDisplay display = egl->eglGetPlatformDisplayEXT(c.platform, c.native, nullptr);
    if (display == EGL_NO_DISPLAY) {
      fail("eglGetPlatformDisplay");
      continue;
    }
    EGLint major = 0, minor = 0;
    if (!egl->eglInitialize(display, &major, &minor)) {
      fail("eglInitialize");
      continue;
    }
    if (!egl->eglBindAPI(EGL_OPENGL_API)) {
      fail("eglBindAPI(OpenGL)");
      egl->eglTerminate(display);
      continue;
    }
    const EGLint config_attribs[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_SURFACE_TYPE, EGL_DONT_CARE, EGL_NONE};
    EGLConfig config;
    EGLint configs = 0;
    if (!egl->eglChooseConfig(display, config_attribs, &config, 1, &configs) || configs == 0) {
      fail("eglChooseConfig(OpenGL)");
      egl->eglTerminate(display);
      continue;
    }
    const EGLint context_attribs[] = {EGL_CONTEXT_MAJOR_VERSION, 4, EGL_CONTEXT_MINOR_VERSION, 3,
                                      EGL_CONTEXT_OPENGL_PROFILE_MASK, EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT, EGL_NONE};
    EGLContext context = egl->eglCreateContext(display, config, EGL_NO_CONTEXT, context_attribs);
    if (context == EGL_NO_CONTEXT) {
      fail("eglCreateContext(GL 4.3 core)");
      egl->eglTerminate(display);
      continue;
    }
    if (!egl->eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, context)) {
      fail("eglMakeCurrent(no surface)");
      egl->eglDestroyContext(display, context);
      egl->eglTerminate(display);
      continue;
    }
    std::unique_ptr<GpuContext> ctx(new GpuContext());
    ctx->gl_ = std::make_unique<detail::GlApi>(*egl);
    std::string gl_error;
    if (!detail::load_gl(*ctx->gl_, gl_error)) {
      failures += (failures.empty() ? "" : "; ") + c.label + ": " + gl_error;
      egl->eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
      egl->eglDestroyContext(display, context);
      egl->eglTerminate(display);
      continue;
    }
    ctx->display_ = display;
    ctx->context_ = context;
    auto str = [&](GLenum name) {
      const GLubyte* s = ctx->gl_->glGetString(name);
      return s ? std::string(reinterpret_cast<const char*>(s)) : std::string("?");
    };
    ctx->renderer_ = str(GL_RENDERER);
    ctx->version_ = str(GL_VERSION);
    ctx->platform_ = c.label;
    return ctx;
  }
  return Error{"EGL: no GL 4.3 core context: " + failures};
}

GpuContext::~GpuContext() {
  if (!gl_ || !display_) return;
  gl_->eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  gl_->eglDestroyContext(display_, context_);
  // The display is not terminated: EGL displays are per-process singletons shared by every
  // context on the same device, and terminating one would pull the rug from another.
}

bool GpuContext::make_current() { return gl_ && gl_->eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, context_); }

}  // namespace ossify::runtime
