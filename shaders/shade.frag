#version 430 core
// Flat shading from screen-space derivatives: no normals needed in the rig.
in vec3 skinned_position;
uniform vec3 light_direction;
uniform vec3 base_color;
out vec4 color;

void main() {
  vec3 n = normalize(cross(dFdx(skinned_position), dFdy(skinned_position)));
  float diffuse = abs(dot(n, normalize(light_direction)));
  color = vec4(base_color * (0.25 + 0.75 * diffuse), 1.0);
}
