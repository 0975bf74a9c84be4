#include "ossify/runtime/gpu_skinner.h"

#include <string>
#include <utility>
#include <vector>

#include "gl_api.h"
#include "gl_program.h"
#include "ossify_shaders.h"

namespace ossify::runtime {
namespace {

}  // namespace

namespace detail {
Status gl_status(const GlApi& gl, const char* what) {
  const GLenum e = gl.glGetError();
  if (e == GL_NO_ERROR) return {};
  return Error{std::string("GL: ") + what + " failed (GL error 0x" + [&] {
    char b[16];
    std::snprintf(b, sizeof b, "%04x", e);
    return std::string(b);
  }() + ")"};
}

Result<GLuint> compile(const GlApi& gl, GLenum stage, const char* source, const char* name) {
  GLuint s = gl.glCreateShader(stage);
  gl.glShaderSource(s, 1, &source, nullptr);
  gl.glCompileShader(s);
  GLint ok = 0;
  gl.glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    char log[2048] = {0};
    gl.glGetShaderInfoLog(s, sizeof log, nullptr, log);
    gl.glDeleteShader(s);
    return Error{std::string("GL: shaders/") + name + " does not compile: " + log};
  }
  return s;
}

// Links `stages` into a program; `capture` names a transform-feedback varying (or null).
Result<GLuint> link(const GlApi& gl, std::initializer_list<std::pair<GLenum, std::pair<const char*, const char*>>> stages,
                    const char* capture) {
  GLuint program = gl.glCreateProgram();
  std::vector<GLuint> shaders;
  for (auto& [stage, src] : stages) {
    auto s = compile(gl, stage, src.first, src.second);
    if (!s) {
      for (GLuint x : shaders) gl.glDeleteShader(x);
      gl.glDeleteProgram(program);
      return s.error();
    }
    gl.glAttachShader(program, *s);
    shaders.push_back(*s);
  }
  if (capture) gl.glTransformFeedbackVaryings(program, 1, &capture, GL_INTERLEAVED_ATTRIBS);
  gl.glLinkProgram(program);
  for (GLuint x : shaders) gl.glDeleteShader(x);
  GLint ok = 0;
  gl.glGetProgramiv(program, GL_LINK_STATUS, &ok);
  if (!ok) {
    char log[2048] = {0};
    gl.glGetProgramInfoLog(program, sizeof log, nullptr, log);
    gl.glDeleteProgram(program);
    return Error{std::string("GL: the skinning program does not link: ") + log};
  }
  return program;
}

}  // namespace detail

namespace {
using detail::gl_status;
using detail::link;
}  // namespace

Result<GpuSkinner> GpuSkinner::create(GpuContext& context, std::span<const float> rest, std::span<const uint16_t> bones,
                                      std::span<const uint16_t> weights, size_t bone_count) {
  const size_t V = rest.size() / 3;
  if (V == 0 || rest.size() != 3 * V || bones.size() != 4 * V || weights.size() != 4 * V || bone_count == 0)
    return Error{"GPU skinning: the skin's spans do not describe V vertices with 4 influences and at least one bone"};
  if (V > 0x7fffffffu / 3) return Error{"GPU skinning: too many vertices"};
  const detail::GlApi& gl = context.gl();
  while (gl.glGetError() != GL_NO_ERROR) {
  }
  GpuSkinner s(context);
  s.vertex_count_ = V;
  s.bone_count_ = bone_count;
  auto compute = link(gl, {{GL_COMPUTE_SHADER, {shaders::k_skin_comp, "skin.comp"}}}, nullptr);
  if (!compute) return compute.error();
  s.compute_program_ = *compute;
  auto capture = link(gl, {{GL_VERTEX_SHADER, {shaders::k_skin_vert, "skin.vert"}}}, "skinned_position");
  if (!capture) return capture.error();
  s.capture_program_ = *capture;

  GLuint buffers[5];
  gl.glGenBuffers(5, buffers);
  s.rest_ = buffers[0], s.bones_ = buffers[1], s.weights_ = buffers[2], s.palette_ = buffers[3], s.skinned_ = buffers[4];
  auto upload = [&](GLuint b, const void* data, size_t bytes, GLenum usage) {
    gl.glBindBuffer(GL_SHADER_STORAGE_BUFFER, b);
    gl.glBufferData(GL_SHADER_STORAGE_BUFFER, GLsizeiptr(bytes), data, usage);
  };
  upload(s.rest_, rest.data(), rest.size_bytes(), GL_STATIC_DRAW);
  upload(s.bones_, bones.data(), bones.size_bytes(), GL_STATIC_DRAW);
  upload(s.weights_, weights.data(), weights.size_bytes(), GL_STATIC_DRAW);
  upload(s.palette_, nullptr, bone_count * sizeof(Matrix3x4), GL_DYNAMIC_DRAW);
  upload(s.skinned_, nullptr, 3 * V * sizeof(float), GL_DYNAMIC_COPY);

  // The drawing path reads the same buffers as vertex attributes.
  gl.glGenVertexArrays(1, &s.vao_);
  gl.glBindVertexArray(s.vao_);
  gl.glBindBuffer(GL_ARRAY_BUFFER, s.rest_);
  gl.glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 0, nullptr);
  gl.glEnableVertexAttribArray(0);
  gl.glBindBuffer(GL_ARRAY_BUFFER, s.bones_);
  gl.glVertexAttribIPointer(1, 4, GL_UNSIGNED_SHORT, 0, nullptr);
  gl.glEnableVertexAttribArray(1);
  gl.glBindBuffer(GL_ARRAY_BUFFER, s.weights_);
  gl.glVertexAttribPointer(2, 4, GL_UNSIGNED_SHORT, GL_TRUE, 0, nullptr);
  gl.glEnableVertexAttribArray(2);
  gl.glBindVertexArray(0);
  gl.glBindBuffer(GL_ARRAY_BUFFER, 0);
  // A context without a surface has no complete default framebuffer, and GL refuses to draw even
  // with the rasterizer off; the capture pass draws into this 1x1 one.
  gl.glGenRenderbuffers(1, &s.capture_rb_);
  gl.glBindRenderbuffer(GL_RENDERBUFFER, s.capture_rb_);
  gl.glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, 1, 1);
  gl.glGenFramebuffers(1, &s.capture_fbo_);
  gl.glBindFramebuffer(GL_FRAMEBUFFER, s.capture_fbo_);
  gl.glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, s.capture_rb_);
  gl.glBindFramebuffer(GL_FRAMEBUFFER, 0);
  if (Status st = gl_status(gl, "uploading the skin"); !st) return Error{st.message()};
  return s;
}

GpuSkinner::GpuSkinner(GpuSkinner&& o) noexcept
    : ctx_(o.ctx_), vertex_count_(o.vertex_count_), bone_count_(o.bone_count_), compute_program_(o.compute_program_),
      capture_program_(o.capture_program_), rest_(o.rest_), bones_(o.bones_),
      weights_(o.weights_), palette_(o.palette_), skinned_(o.skinned_), vao_(o.vao_), capture_fbo_(o.capture_fbo_),
      capture_rb_(o.capture_rb_) {
  o.ctx_ = nullptr;
}

GpuSkinner::~GpuSkinner() {
  if (!ctx_) return;
  const detail::GlApi& gl = ctx_->gl();
  GLuint buffers[5] = {rest_, bones_, weights_, palette_, skinned_};
  gl.glDeleteBuffers(5, buffers);
  gl.glDeleteVertexArrays(1, &vao_);
  gl.glDeleteFramebuffers(1, &capture_fbo_);
  gl.glDeleteRenderbuffers(1, &capture_rb_);
  gl.glDeleteProgram(compute_program_);
  gl.glDeleteProgram(capture_program_);
}

Status GpuSkinner::upload_palette(std::span<const Matrix3x4> palette) {
  if (palette.size() != bone_count_) return Error{"GPU skinning: the palette has the wrong number of bones"};
  const detail::GlApi& gl = ctx_->gl();
  gl.glBindBuffer(GL_SHADER_STORAGE_BUFFER, palette_);
  gl.glBufferSubData(GL_SHADER_STORAGE_BUFFER, 0, GLsizeiptr(palette.size_bytes()), palette.data());
  gl.glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 3, palette_);
  return {};
}

Status GpuSkinner::dispatch(std::span<const Matrix3x4> palette) {
  if (Status st = upload_palette(palette); !st) return st;
  const detail::GlApi& gl = ctx_->gl();
  gl.glUseProgram(compute_program_);
  gl.glUniform1ui(gl.glGetUniformLocation(compute_program_, "vertex_count"), GLuint(vertex_count_));
  gl.glUniform1ui(gl.glGetUniformLocation(compute_program_, "max_bone"), GLuint(bone_count_ - 1));
  gl.glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 0, rest_);
  gl.glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 1, bones_);
  gl.glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 2, weights_);
  gl.glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 4, skinned_);
  const size_t groups = (vertex_count_ + 63) / 64;
  // GL guarantees at least 65535 work groups per dimension; spread larger meshes over y.
  const GLuint gx = GLuint(std::min<size_t>(groups, 65535)), gy = GLuint((groups + 65534) / 65535);
  if (gy > 1) return Error{"GPU skinning: more than 4 million vertices is not supported by one dispatch"};
  gl.glDispatchCompute(gx, gy, 1);
  gl.glMemoryBarrier(GL_BUFFER_UPDATE_BARRIER_BIT | GL_SHADER_STORAGE_BARRIER_BIT);
  gl.glFinish();
  return gl_status(gl, "the skinning dispatch");
}

Status GpuSkinner::read_back(std::span<float> out) {
  if (out.size() != 3 * vertex_count_) return Error{"GPU skinning: the output span is not V x 3"};
  const detail::GlApi& gl = ctx_->gl();
  gl.glBindBuffer(GL_SHADER_STORAGE_BUFFER, skinned_);
  gl.glGetBufferSubData(GL_SHADER_STORAGE_BUFFER, 0, GLsizeiptr(out.size_bytes()), out.data());
  return gl_status(gl, "reading back the skinned positions");
}

Status GpuSkinner::skin(std::span<const Matrix3x4> palette, std::span<float> out) {
  if (Status st = dispatch(palette); !st) return st;
  return read_back(out);
}

Status GpuSkinner::skin_vertex_shader(std::span<const Matrix3x4> palette, std::span<float> out) {
  if (out.size() != 3 * vertex_count_) return Error{"GPU skinning: the output span is not V x 3"};
  if (Status st = upload_palette(palette); !st) return st;
  const detail::GlApi& gl = ctx_->gl();
  gl.glUseProgram(capture_program_);
  gl.glUniform1ui(gl.glGetUniformLocation(capture_program_, "max_bone"), GLuint(bone_count_ - 1));
  const float identity[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  gl.glUniformMatrix4fv(gl.glGetUniformLocation(capture_program_, "view_projection"), 1, GL_FALSE, identity);
  gl.glBindFramebuffer(GL_FRAMEBUFFER, capture_fbo_);
  gl.glBindVertexArray(vao_);
  gl.glBindBufferBase(GL_TRANSFORM_FEEDBACK_BUFFER, 0, skinned_);
  gl.glEnable(GL_RASTERIZER_DISCARD);
  gl.glBeginTransformFeedback(GL_POINTS);
  gl.glDrawArrays(GL_POINTS, 0, GLsizei(vertex_count_));
  gl.glEndTransformFeedback();
  gl.glDisable(GL_RASTERIZER_DISCARD);
  gl.glBindVertexArray(0);
  gl.glBindFramebuffer(GL_FRAMEBUFFER, 0);
  gl.glFinish();
  if (Status st = gl_status(gl, "the vertex-shader skinning pass"); !st) return st;
  return read_back(out);
}

}  // namespace ossify::runtime
