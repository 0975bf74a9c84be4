#version 430 core
// The skeleton overlay: joints as points, bones as lines, in one flat colour.
layout(location = 0) in vec3 position;
uniform mat4 view_projection;
uniform float point_size;
void main() {
  gl_Position = view_projection * vec4(position, 1.0);
  gl_PointSize = point_size;
}
