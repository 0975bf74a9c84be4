// Offscreen drawing of a skinned rig for pictures (`ossify render`): an RGBA8 + depth framebuffer,
// the mesh through shaders/skin.vert with per-vertex colours and Lambert shading, the input frame
// beside it, and the skeleton on top. Pixels come back top row first.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "ossify/formats/result.h"
#include "ossify/runtime/gpu_skinner.h"

namespace ossify::runtime {

// A rectangle of the image in pixels, origin at the bottom left (GL's convention).
struct Viewport {
  int x = 0, y = 0, width = 0, height = 0;
};

// An orthographic camera that fits the box of `positions` (V x 3) into a viewport of the given
// aspect (width / height) with a 10% margin. It looks along the axis where the box is thinnest
// (the side of a character), with +Y up unless Y is that axis (then +Z). Column-major 4x4.
void fit_camera(std::span<const float> positions, float aspect, float view_projection[16]);

class GpuRenderer {
 public:
  // `skinner` (and its context, current) must outlive the renderer; `triangles` index its vertices.
  static Result<GpuRenderer> create(GpuSkinner& skinner, std::span<const uint32_t> triangles, int width, int height);
  GpuRenderer(GpuRenderer&& other) noexcept;
  GpuRenderer& operator=(GpuRenderer&&) = delete;
  ~GpuRenderer();

  int width() const { return width_; }
  int height() const { return height_; }

  // Per-vertex colours, V x 3 in [0, 1].
  Status set_colors(std::span<const float> rgb);
  Status clear(float r, float g, float b);
  // The rig skinned by `palette`.
  Status draw_skinned(std::span<const Matrix3x4> palette, const float view_projection[16], const Viewport& viewport);
  // Positions as they are (V x 3), for example the input frame beside the rig.
  Status draw_static(std::span<const float> positions, const float view_projection[16], const Viewport& viewport);
  // Joints (J x 3) as points and parent-child bones as lines, over everything drawn so far.
  Status draw_skeleton(std::span<const float> joints, std::span<const int32_t> parents, const float view_projection[16],
                       const Viewport& viewport);
  // The image, width x height x 4 bytes, top row first.
  Status read_pixels(std::vector<uint8_t>& rgba);

 private:
  explicit GpuRenderer(GpuSkinner& s) : skinner_(&s) {}
  GpuSkinner* skinner_;
  int width_ = 0, height_ = 0;
  size_t index_count_ = 0;
  unsigned mesh_program_ = 0, overlay_program_ = 0;
  unsigned fbo_ = 0, color_rb_ = 0, depth_rb_ = 0;
  unsigned indices_ = 0, colors_ = 0, static_positions_ = 0, static_vao_ = 0, overlay_vbo_ = 0, overlay_vao_ = 0;
};

}  // namespace ossify::runtime
