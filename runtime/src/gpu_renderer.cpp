#include "ossify/runtime/gpu_renderer.h"

#include <algorithm>
#include <cmath>

#include "gl_api.h"
#include "gl_program.h"
#include "ossify_shaders.h"

namespace ossify::runtime {

void fit_camera(std::span<const float> positions, float aspect, float m[16]) {
  float lo[3] = {1e30f, 1e30f, 1e30f}, hi[3] = {-1e30f, -1e30f, -1e30f};
  for (size_t n = 0; n + 2 < positions.size(); n += 3)
    for (int c = 0; c < 3; ++c) lo[c] = std::min(lo[c], positions[n + size_t(c)]), hi[c] = std::max(hi[c], positions[n + size_t(c)]);
  float ext[3], mid[3];
  for (int c = 0; c < 3; ++c) ext[c] = std::max(hi[c] - lo[c], 1e-6f), mid[c] = 0.5f * (hi[c] + lo[c]);
  const int back = int(std::min_element(ext, ext + 3) - ext);
  const int up = back == 1 ? 2 : 1;
  const int right = 3 - back - up;
  // right = up x back keeps the frame right-handed.
  float r[3] = {0, 0, 0}, u[3] = {0, 0, 0}, b[3] = {0, 0, 0};
  u[up] = 1, b[back] = 1;
  r[0] = u[1] * b[2] - u[2] * b[1], r[1] = u[2] * b[0] - u[0] * b[2], r[2] = u[0] * b[1] - u[1] * b[0];
  float half_w = 0.55f * ext[right], half_h = 0.55f * ext[up];
  if (half_w / half_h < aspect) half_w = half_h * aspect; else half_h = half_w / aspect;
  const float half_d = 0.6f * std::sqrt(ext[0] * ext[0] + ext[1] * ext[1] + ext[2] * ext[2]);
  // Rows of the 3x4 map p -> ((p−mid)·r / hw, (p−mid)·u / hh, −(p−mid)·b / hd), stored column-major.
  const float* axes[3] = {r, u, b};
  const float scale[3] = {1 / half_w, 1 / half_h, -1 / half_d};
  std::fill(m, m + 16, 0.0f);
  for (int row = 0; row < 3; ++row) {
    float t = 0;
    for (int c = 0; c < 3; ++c) m[4 * c + row] = axes[row][c] * scale[row], t -= axes[row][c] * mid[c] * scale[row];
    m[12 + row] = t;
  }
  m[15] = 1;
}

Result<GpuRenderer> GpuRenderer::create(GpuSkinner& skinner, std::span<const uint32_t> triangles, int width, int height) {
  if (width < 1 || height < 1 || width > 16384 || height > 16384) return Error{"render: the image size must be 1..16384 a side"};
  const detail::GlApi& gl = skinner.context().gl();
  for (uint32_t v : triangles)
    if (v >= skinner.vertex_count()) return Error{"render: a triangle names a vertex outside the mesh"};
  GpuRenderer r(skinner);
  r.width_ = width, r.height_ = height, r.index_count_ = triangles.size();
  auto mesh = detail::link(gl, {{GL_VERTEX_SHADER, {shaders::k_skin_vert, "skin.vert"}}, {GL_FRAGMENT_SHADER, {shaders::k_shade_frag, "shade.frag"}}},
                           nullptr);
  if (!mesh) return mesh.error();
  r.mesh_program_ = *mesh;
  auto overlay = detail::link(gl, {{GL_VERTEX_SHADER, {shaders::k_overlay_vert, "overlay.vert"}}, {GL_FRAGMENT_SHADER, {shaders::k_overlay_frag, "overlay.frag"}}},
                              nullptr);
  if (!overlay) return overlay.error();
  r.overlay_program_ = *overlay;

  gl.glGenRenderbuffers(1, &r.color_rb_);
  gl.glBindRenderbuffer(GL_RENDERBUFFER, r.color_rb_);
  gl.glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, width, height);
  gl.glGenRenderbuffers(1, &r.depth_rb_);
  gl.glBindRenderbuffer(GL_RENDERBUFFER, r.depth_rb_);
  gl.glRenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT24, width, height);
  gl.glGenFramebuffers(1, &r.fbo_);
  gl.glBindFramebuffer(GL_FRAMEBUFFER, r.fbo_);
  gl.glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, r.color_rb_);
  gl.glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, r.depth_rb_);
  if (gl.glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE) return Error{"render: the framebuffer is incomplete"};

  const size_t V = skinner.vertex_count();
  GLuint buffers[4];
  gl.glGenBuffers(4, buffers);
  r.indices_ = buffers[0], r.colors_ = buffers[1], r.static_positions_ = buffers[2], r.overlay_vbo_ = buffers[3];
  std::vector<float> grey(3 * V, 0.7f);
  gl.glBindBuffer(GL_ARRAY_BUFFER, r.colors_);
  gl.glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(grey.size() * 4), grey.data(), GL_DYNAMIC_DRAW);
  gl.glBindBuffer(GL_ARRAY_BUFFER, r.static_positions_);
  gl.glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(3 * V * 4), nullptr, GL_DYNAMIC_DRAW);
  // The skinner's vertex array gains the colour attribute and the triangles.
  gl.glBindVertexArray(skinner.vertex_array());
  gl.glBindBuffer(GL_ARRAY_BUFFER, r.colors_);
  gl.glVertexAttribPointer(3, 3, GL_FLOAT, GL_FALSE, 0, nullptr);
  gl.glEnableVertexAttribArray(3);
  gl.glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, r.indices_);
  gl.glBufferData(GL_ELEMENT_ARRAY_BUFFER, GLsizeiptr(triangles.size_bytes()), triangles.data(), GL_STATIC_DRAW);
  // The static mesh: its own positions, the same colours and triangles.
  gl.glGenVertexArrays(1, &r.static_vao_);
  gl.glBindVertexArray(r.static_vao_);
  gl.glBindBuffer(GL_ARRAY_BUFFER, r.static_positions_);
  gl.glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 0, nullptr);
  gl.glEnableVertexAttribArray(0);
  gl.glBindBuffer(GL_ARRAY_BUFFER, r.colors_);
  gl.glVertexAttribPointer(3, 3, GL_FLOAT, GL_FALSE, 0, nullptr);
  gl.glEnableVertexAttribArray(3);
  gl.glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, r.indices_);
  gl.glGenVertexArrays(1, &r.overlay_vao_);
  gl.glBindVertexArray(r.overlay_vao_);
  gl.glBindBuffer(GL_ARRAY_BUFFER, r.overlay_vbo_);
  gl.glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 0, nullptr);
  gl.glEnableVertexAttribArray(0);
  gl.glBindVertexArray(0);
  gl.glBindBuffer(GL_ARRAY_BUFFER, 0);
  gl.glBindFramebuffer(GL_FRAMEBUFFER, 0);
  if (Status st = detail::gl_status(gl, "setting up the renderer"); !st) return Error{st.message()};
  return r;
}

GpuRenderer::GpuRenderer(GpuRenderer&& o) noexcept
    : skinner_(o.skinner_), width_(o.width_), height_(o.height_), index_count_(o.index_count_), mesh_program_(o.mesh_program_),
      overlay_program_(o.overlay_program_), fbo_(o.fbo_), color_rb_(o.color_rb_), depth_rb_(o.depth_rb_), indices_(o.indices_),
      colors_(o.colors_), static_positions_(o.static_positions_), static_vao_(o.static_vao_), overlay_vbo_(o.overlay_vbo_),
      overlay_vao_(o.overlay_vao_) {
  o.skinner_ = nullptr;
}

GpuRenderer::~GpuRenderer() {
  if (!skinner_) return;
  const detail::GlApi& gl = skinner_->context().gl();
  GLuint buffers[4] = {indices_, colors_, static_positions_, overlay_vbo_};
  gl.glDeleteBuffers(4, buffers);
  GLuint vaos[2] = {static_vao_, overlay_vao_};
  gl.glDeleteVertexArrays(2, vaos);
  gl.glDeleteFramebuffers(1, &fbo_);
  GLuint rbs[2] = {color_rb_, depth_rb_};
  gl.glDeleteRenderbuffers(2, rbs);
  gl.glDeleteProgram(mesh_program_);
  gl.glDeleteProgram(overlay_program_);
}

Status GpuRenderer::set_colors(std::span<const float> rgb) {
  if (rgb.size() != 3 * skinner_->vertex_count()) return Error{"render: colours must be V x 3"};
  const detail::GlApi& gl = skinner_->context().gl();
  gl.glBindBuffer(GL_ARRAY_BUFFER, colors_);
  gl.glBufferSubData(GL_ARRAY_BUFFER, 0, GLsizeiptr(rgb.size_bytes()), rgb.data());
  gl.glBindBuffer(GL_ARRAY_BUFFER, 0);
  return detail::gl_status(gl, "uploading colours");
}

Status GpuRenderer::clear(float r, float g, float b) {
  const detail::GlApi& gl = skinner_->context().gl();
  gl.glBindFramebuffer(GL_FRAMEBUFFER, fbo_);
  gl.glViewport(0, 0, width_, height_);
  gl.glClearColor(r, g, b, 1.0f);
  gl.glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  return detail::gl_status(gl, "clearing");
}

namespace {
void use_mesh_program(const detail::GlApi& gl, GLuint program, const float vp[16], const Viewport& v, bool unskinned, GLuint max_bone) {
  gl.glViewport(v.x, v.y, v.width, v.height);
  gl.glEnable(GL_DEPTH_TEST);
  gl.glDepthFunc(GL_LESS);
  gl.glUseProgram(program);
  gl.glUniformMatrix4fv(gl.glGetUniformLocation(program, "view_projection"), 1, GL_FALSE, vp);
  gl.glUniform1i(gl.glGetUniformLocation(program, "unskinned"), unskinned ? 1 : 0);
  gl.glUniform1ui(gl.glGetUniformLocation(program, "max_bone"), max_bone);
  gl.glUniform3f(gl.glGetUniformLocation(program, "light_direction"), 0.3f, 0.5f, 1.0f);
}
}  // namespace

Status GpuRenderer::draw_skinned(std::span<const Matrix3x4> palette, const float vp[16], const Viewport& v) {
  if (Status st = skinner_->upload_palette(palette); !st) return st;
  const detail::GlApi& gl = skinner_->context().gl();
  gl.glBindFramebuffer(GL_FRAMEBUFFER, fbo_);
  use_mesh_program(gl, mesh_program_, vp, v, false, GLuint(skinner_->bone_count() - 1));
  gl.glBindVertexArray(skinner_->vertex_array());
  gl.glDrawElements(GL_TRIANGLES, GLsizei(index_count_), GL_UNSIGNED_INT, nullptr);
  gl.glBindVertexArray(0);
  return detail::gl_status(gl, "drawing the skinned mesh");
}

Status GpuRenderer::draw_static(std::span<const float> positions, const float vp[16], const Viewport& v) {
  if (positions.size() != 3 * skinner_->vertex_count()) return Error{"render: the static positions must be V x 3"};
  const detail::GlApi& gl = skinner_->context().gl();
  gl.glBindBuffer(GL_ARRAY_BUFFER, static_positions_);
  gl.glBufferSubData(GL_ARRAY_BUFFER, 0, GLsizeiptr(positions.size_bytes()), positions.data());
  gl.glBindFramebuffer(GL_FRAMEBUFFER, fbo_);
  use_mesh_program(gl, mesh_program_, vp, v, true, 0);
  gl.glBindVertexArray(static_vao_);
  gl.glDrawElements(GL_TRIANGLES, GLsizei(index_count_), GL_UNSIGNED_INT, nullptr);
  gl.glBindVertexArray(0);
  return detail::gl_status(gl, "drawing the input mesh");
}

Status GpuRenderer::draw_skeleton(std::span<const float> joints, std::span<const int32_t> parents, const float vp[16], const Viewport& v) {
  if (joints.size() != 3 * parents.size()) return Error{"render: joints must be J x 3"};
  std::vector<float> lines;
  for (size_t j = 0; j < parents.size(); ++j)
    if (parents[j] >= 0 && size_t(parents[j]) < parents.size()) {
      lines.insert(lines.end(), &joints[3 * size_t(parents[j])], &joints[3 * size_t(parents[j])] + 3);
      lines.insert(lines.end(), &joints[3 * j], &joints[3 * j] + 3);
    }
  const detail::GlApi& gl = skinner_->context().gl();
  gl.glBindFramebuffer(GL_FRAMEBUFFER, fbo_);
  gl.glViewport(v.x, v.y, v.width, v.height);
  gl.glDisable(GL_DEPTH_TEST);
  gl.glEnable(GL_PROGRAM_POINT_SIZE);
  gl.glUseProgram(overlay_program_);
  gl.glUniformMatrix4fv(gl.glGetUniformLocation(overlay_program_, "view_projection"), 1, GL_FALSE, vp);
  gl.glBindVertexArray(overlay_vao_);
  gl.glBindBuffer(GL_ARRAY_BUFFER, overlay_vbo_);
  const size_t bytes = std::max(lines.size(), joints.size()) * 4;
  gl.glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(bytes), nullptr, GL_STREAM_DRAW);
  if (!lines.empty()) {
    gl.glBufferSubData(GL_ARRAY_BUFFER, 0, GLsizeiptr(lines.size() * 4), lines.data());
    gl.glUniform3f(gl.glGetUniformLocation(overlay_program_, "overlay_color"), 1.0f, 1.0f, 1.0f);
    gl.glUniform1f(gl.glGetUniformLocation(overlay_program_, "point_size"), 1.0f);
    gl.glDrawArrays(GL_LINES, 0, GLsizei(lines.size() / 3));
  }
  gl.glBufferSubData(GL_ARRAY_BUFFER, 0, GLsizeiptr(joints.size() * 4), joints.data());
  gl.glUniform3f(gl.glGetUniformLocation(overlay_program_, "overlay_color"), 1.0f, 0.85f, 0.1f);
  gl.glUniform1f(gl.glGetUniformLocation(overlay_program_, "point_size"), 7.0f);
  gl.glDrawArrays(GL_POINTS, 0, GLsizei(parents.size()));
  gl.glBindVertexArray(0);
  gl.glBindBuffer(GL_ARRAY_BUFFER, 0);
  gl.glDisable(GL_PROGRAM_POINT_SIZE);
  return detail::gl_status(gl, "drawing the skeleton");
}

Status GpuRenderer::read_pixels(std::vector<uint8_t>& rgba) {
  const detail::GlApi& gl = skinner_->context().gl();
  rgba.resize(size_t(width_) * size_t(height_) * 4);
  gl.glBindFramebuffer(GL_FRAMEBUFFER, fbo_);
  gl.glFinish();
  gl.glPixelStorei(GL_PACK_ALIGNMENT, 1);
  gl.glReadPixels(0, 0, width_, height_, GL_RGBA, GL_UNSIGNED_BYTE, rgba.data());
  gl.glBindFramebuffer(GL_FRAMEBUFFER, 0);
  // GL's rows run bottom up; images run top down.
  const size_t row = size_t(width_) * 4;
  std::vector<uint8_t> tmp(row);
  for (int y = 0; y < height_ / 2; ++y) {
    uint8_t* a = rgba.data() + size_t(y) * row;
    uint8_t* b = rgba.data() + size_t(height_ - 1 - y) * row;
    std::copy_n(a, row, tmp.data());
    std::copy_n(b, row, a);
    std::copy_n(tmp.data(), row, b);
  }
  return detail::gl_status(gl, "reading pixels");
}

}  // namespace ossify::runtime
