// OpenGL and EGL entry points, resolved at run time: libEGL.so.1 is opened with dlopen and every
// GL function comes from eglGetProcAddress. A game that only skins on the CPU therefore needs no
// GL library at all, and a machine without EGL gets an error value instead of a loader failure.
// Private to ossify_runtime.
#pragma once

#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <GL/glcorearb.h>

#include <string>

namespace ossify::runtime::detail {

#define OSSIFY_EGL_FUNCTIONS(X)                                \
  X(PFNEGLGETERRORPROC, eglGetError)                           \
  X(PFNEGLQUERYSTRINGPROC, eglQueryString)                     \
  X(PFNEGLINITIALIZEPROC, eglInitialize)                       \
  X(PFNEGLTERMINATEPROC, eglTerminate)                         \
  X(PFNEGLBINDAPIPROC, eglBindAPI)                             \
  X(PFNEGLCHOOSECONFIGPROC, eglChooseConfig)                   \
  X(PFNEGLCREATECONTEXTPROC, eglCreateContext)                 \
  X(PFNEGLDESTROYCONTEXTPROC, eglDestroyContext)               \
  X(PFNEGLMAKECURRENTPROC, eglMakeCurrent)                     \
  X(PFNEGLCREATEPBUFFERSURFACEPROC, eglCreatePbufferSurface)   \
  X(PFNEGLDESTROYSURFACEPROC, eglDestroySurface)

#define OSSIFY_EGL_EXT_FUNCTIONS(X)                            \
  X(PFNEGLQUERYDEVICESEXTPROC, eglQueryDevicesEXT)             \
  X(PFNEGLQUERYDEVICESTRINGEXTPROC, eglQueryDeviceStringEXT)   \
  X(PFNEGLGETPLATFORMDISPLAYEXTPROC, eglGetPlatformDisplayEXT)

#define OSSIFY_GL_FUNCTIONS(X)                                              \
  X(PFNGLGETSTRINGPROC, glGetString)                                        \
  X(PFNGLGETERRORPROC, glGetError)                                          \
  X(PFNGLGETINTEGERVPROC, glGetIntegerv)                                    \
  X(PFNGLCREATESHADERPROC, glCreateShader)                                  \
  X(PFNGLSHADERSOURCEPROC, glShaderSource)                                  \
  X(PFNGLCOMPILESHADERPROC, glCompileShader)                                \
  X(PFNGLGETSHADERIVPROC, glGetShaderiv)                                    \
  X(PFNGLGETSHADERINFOLOGPROC, glGetShaderInfoLog)                          \
  X(PFNGLDELETESHADERPROC, glDeleteShader)                                  \
  X(PFNGLCREATEPROGRAMPROC, glCreateProgram)                                \
  X(PFNGLATTACHSHADERPROC, glAttachShader)                                  \
  X(PFNGLLINKPROGRAMPROC, glLinkProgram)                                    \
  X(PFNGLGETPROGRAMIVPROC, glGetProgramiv)                                  \
  X(PFNGLGETPROGRAMINFOLOGPROC, glGetProgramInfoLog)                        \
  X(PFNGLDELETEPROGRAMPROC, glDeleteProgram)                                \
  X(PFNGLUSEPROGRAMPROC, glUseProgram)                                      \
  X(PFNGLGETUNIFORMLOCATIONPROC, glGetUniformLocation)                      \
  X(PFNGLUNIFORM1UIPROC, glUniform1ui)                                      \
  X(PFNGLUNIFORM3FPROC, glUniform3f)                                        \
  X(PFNGLUNIFORMMATRIX4FVPROC, glUniformMatrix4fv)                          \
  X(PFNGLTRANSFORMFEEDBACKVARYINGSPROC, glTransformFeedbackVaryings)        \
  X(PFNGLGENBUFFERSPROC, glGenBuffers)                                      \
  X(PFNGLDELETEBUFFERSPROC, glDeleteBuffers)                                \
  X(PFNGLBINDBUFFERPROC, glBindBuffer)                                      \
  X(PFNGLBINDBUFFERBASEPROC, glBindBufferBase)                              \
  X(PFNGLBUFFERDATAPROC, glBufferData)                                      \
  X(PFNGLBUFFERSUBDATAPROC, glBufferSubData)                                \
  X(PFNGLGETBUFFERSUBDATAPROC, glGetBufferSubData)                          \
  X(PFNGLDISPATCHCOMPUTEPROC, glDispatchCompute)                            \
  X(PFNGLMEMORYBARRIERPROC, glMemoryBarrier)                                \
  X(PFNGLFINISHPROC, glFinish)                                              \
  X(PFNGLGENVERTEXARRAYSPROC, glGenVertexArrays)                            \
  X(PFNGLBINDVERTEXARRAYPROC, glBindVertexArray)                            \
  X(PFNGLDELETEVERTEXARRAYSPROC, glDeleteVertexArrays)                      \
  X(PFNGLVERTEXATTRIBPOINTERPROC, glVertexAttribPointer)                    \
  X(PFNGLVERTEXATTRIBIPOINTERPROC, glVertexAttribIPointer)                  \
  X(PFNGLENABLEVERTEXATTRIBARRAYPROC, glEnableVertexAttribArray)            \
  X(PFNGLBEGINTRANSFORMFEEDBACKPROC, glBeginTransformFeedback)              \
  X(PFNGLENDTRANSFORMFEEDBACKPROC, glEndTransformFeedback)                  \
  X(PFNGLENABLEPROC, glEnable)                                              \
  X(PFNGLDISABLEPROC, glDisable)                                            \
  X(PFNGLDRAWARRAYSPROC, glDrawArrays)                                      \
  X(PFNGLDRAWELEMENTSPROC, glDrawElements)                                  \
  X(PFNGLVIEWPORTPROC, glViewport)                                          \
  X(PFNGLCLEARCOLORPROC, glClearColor)                                      \
  X(PFNGLCLEARPROC, glClear)                                                \
  X(PFNGLREADPIXELSPROC, glReadPixels)                                      \
  X(PFNGLPIXELSTOREIPROC, glPixelStorei)                                    \
  X(PFNGLGENFRAMEBUFFERSPROC, glGenFramebuffers)                            \
  X(PFNGLDELETEFRAMEBUFFERSPROC, glDeleteFramebuffers)                      \
  X(PFNGLBINDFRAMEBUFFERPROC, glBindFramebuffer)                            \
  X(PFNGLFRAMEBUFFERRENDERBUFFERPROC, glFramebufferRenderbuffer)            \
  X(PFNGLCHECKFRAMEBUFFERSTATUSPROC, glCheckFramebufferStatus)              \
  X(PFNGLGENRENDERBUFFERSPROC, glGenRenderbuffers)                          \
  X(PFNGLDELETERENDERBUFFERSPROC, glDeleteRenderbuffers)                    \
  X(PFNGLBINDRENDERBUFFERPROC, glBindRenderbuffer)                          \
  X(PFNGLRENDERBUFFERSTORAGEPROC, glRenderbufferStorage)                    \
  X(PFNGLUNIFORM1IPROC, glUniform1i)                                        \
  X(PFNGLUNIFORM1FPROC, glUniform1f)                                        \
  X(PFNGLDEPTHFUNCPROC, glDepthFunc)                                        \
  X(PFNGLDISABLEVERTEXATTRIBARRAYPROC, glDisableVertexAttribArray)

struct GlApi {
#define OSSIFY_DECLARE(type, name) type name = nullptr;
  OSSIFY_EGL_FUNCTIONS(OSSIFY_DECLARE)
  OSSIFY_EGL_EXT_FUNCTIONS(OSSIFY_DECLARE)
  OSSIFY_GL_FUNCTIONS(OSSIFY_DECLARE)
#undef OSSIFY_DECLARE
  PFNEGLGETPROCADDRESSPROC eglGetProcAddress = nullptr;
};

// Opens libEGL once per process and fills the EGL part (extension functions may stay null).
// Returns null with `error` set when libEGL cannot be opened.
const GlApi* load_egl(std::string& error);

// Fills the GL part through eglGetProcAddress; call with a context current. False with `error`
// naming the first missing function.
bool load_gl(GlApi& api, std::string& error);

}  // namespace ossify::runtime::detail
