#version 430 core
// The drawing path: the same skinning in a vertex shader. Joints are integer attributes (read with
// glVertexAttribIPointer), weights normalized unsigned shorts. skinned_position is captured by
// transform feedback in the tests; gl_Position feeds the rasterizer for `ossify render`.
layout(location = 0) in vec3 position;
layout(location = 1) in uvec4 joints;
layout(location = 2) in vec4 weights;

layout(std430, binding = 3) readonly buffer Palette { vec4 palette[]; };  // J x 3 rows [R | t]

uniform uint max_bone;
uniform mat4 view_projection;

out vec3 skinned_position;

void main() {
  vec4 p = vec4(position, 1.0);
  vec3 o = vec3(0.0);
  for (int s = 0; s < 4; ++s) {
    uint j = min(joints[s], max_bone);
    o += weights[s] * vec3(dot(palette[3u * j], p), dot(palette[3u * j + 1u], p), dot(palette[3u * j + 2u], p));
  }
  skinned_position = o;
  gl_Position = view_projection * vec4(o, 1.0);
}
