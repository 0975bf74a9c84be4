#version 430 core
// The drawing path: the same skinning in a vertex shader. Joints are integer attributes (read with
// glVertexAttribIPointer), weights normalized unsigned shorts. skinned_position is captured by
// transform feedback in the tests; gl_Position feeds the rasterizer for `ossify render`.
layout(location = 0) in vec3 position;
layout(location = 1) in uvec4 joints;
layout(location = 2) in vec4 weights;
layout(location = 3) in vec3 color;

layout(std430, binding = 3) readonly buffer Palette { vec4 palette[]; };  // J x 3 rows [R | t]

uniform uint max_bone;
uniform mat4 view_projection;
uniform bool unskinned;  // draw `position` as it is (the input frame beside the rig)

out vec3 skinned_position;
out vec3 vertex_color;

void main() {
  vec4 p = vec4(position, 1.0);
  vec3 o = vec3(0.0);
  if (unskinned) {
    o = position;
  } else {
    for (int s = 0; s < 4; ++s) {
      uint j = min(joints[s], max_bone);
      o += weights[s] * vec3(dot(palette[3u * j], p), dot(palette[3u * j + 1u], p), dot(palette[3u * j + 2u], p));
    }
  }
  skinned_position = o;
  vertex_color = color;
  gl_Position = view_projection * vec4(o, 1.0);
}
