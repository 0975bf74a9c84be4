// Linear-blend skinning on the GPU. The rest positions, bone indices and unorm16 weights are uploaded
// once; each call uploads the palette (an SSBO, so any bone count fits) and skins every vertex,
// either with the compute shader (shaders/skin.comp) or through the drawing path's vertex shader
// (shaders/skin.vert) captured by transform feedback. Index letters: i vertex, j bone.
#pragma once

#include <cstdint>
#include <span>

#include "ossify/formats/result.h"
#include "ossify/runtime/gpu_context.h"
#include "ossify/runtime/skinning_job.h"

namespace ossify::runtime {

class GpuSkinner {
 public:
  // Compiles the shaders and uploads the skin: rest V x 3, bones V x 4, weights V x 4 unorm16
  // (see weights_to_unorm16). `context` must be current and outlive the skinner.
  static Result<GpuSkinner> create(GpuContext& context, std::span<const float> rest_positions,
                                   std::span<const uint16_t> bones, std::span<const uint16_t> weights_unorm16,
                                   size_t bone_count);
  GpuSkinner(GpuSkinner&& other) noexcept;
  GpuSkinner& operator=(GpuSkinner&&) = delete;
  ~GpuSkinner();

  size_t vertex_count() const { return vertex_count_; }

  // Compute path: uploads `palette` (bone_count entries), dispatches, and waits. Then read_back.
  Status dispatch(std::span<const Matrix3x4> palette);
  // Copies the last skinned positions (V x 3) into `out`.
  Status read_back(std::span<float> out);
  // dispatch + read_back.
  Status skin(std::span<const Matrix3x4> palette, std::span<float> out);

  // Drawing path: the vertex shader skins every vertex (points, rasterizer off) and transform
  // feedback captures the positions into `out` (V x 3).
  Status skin_vertex_shader(std::span<const Matrix3x4> palette, std::span<float> out);

  // For a renderer drawing with shaders/skin.vert: the vertex array (attributes 0 position,
  // 1 integer joints, 2 weights), and the palette upload into binding 3.
  unsigned vertex_array() const { return vao_; }
  size_t bone_count() const { return bone_count_; }
  GpuContext& context() const { return *ctx_; }
  Status upload_palette(std::span<const Matrix3x4> palette);

 private:
  GpuSkinner(GpuContext& context) : ctx_(&context) {}
  GpuContext* ctx_;
  size_t vertex_count_ = 0, bone_count_ = 0;
  unsigned compute_program_ = 0, capture_program_ = 0;
  unsigned rest_ = 0, bones_ = 0, weights_ = 0, palette_ = 0, skinned_ = 0, vao_ = 0, capture_fbo_ = 0, capture_rb_ = 0;
};

}  // namespace ossify::runtime
