#version 430 core
// Lambert shading with face normals from screen-space derivatives: no normals needed in the rig.
in vec3 skinned_position;
in vec3 vertex_color;
uniform vec3 light_direction;
out vec4 color;

void main() {
  vec3 n = normalize(cross(dFdx(skinned_position), dFdy(skinned_position)));
  float diffuse = abs(dot(n, normalize(light_direction)));
  color = vec4(vertex_color * (0.35 + 0.65 * diffuse), 1.0);
}
