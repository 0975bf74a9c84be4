#version 430 core
// Linear-blend skinning, one invocation per vertex: v' = sum_s w_s (R_j v + t_j).
// Bone indices and unorm16 weights arrive exactly as the CPU holds them (uint16 x 4 each per
// vertex), two per uint, little-endian.
layout(local_size_x = 64) in;

layout(std430, binding = 0) readonly buffer RestPositions { float rest[]; };    // V x 3
layout(std430, binding = 1) readonly buffer Bones { uint bones[]; };            // V x 2 (4 x uint16)
layout(std430, binding = 2) readonly buffer Weights { uint weights[]; };        // V x 2 (4 x unorm16)
layout(std430, binding = 3) readonly buffer Palette { vec4 palette[]; };        // J x 3 rows [R | t]
layout(std430, binding = 4) writeonly buffer Skinned { float skinned[]; };      // V x 3

uniform uint vertex_count;
uniform uint max_bone;

void main() {
  uint i = gl_GlobalInvocationID.x;
  if (i >= vertex_count) return;
  vec4 p = vec4(rest[3u * i], rest[3u * i + 1u], rest[3u * i + 2u], 1.0);
  uint b01 = bones[2u * i], b23 = bones[2u * i + 1u];
  uint b[4] = uint[4](b01 & 0xffffu, b01 >> 16, b23 & 0xffffu, b23 >> 16);
  vec2 w01 = unpackUnorm2x16(weights[2u * i]), w23 = unpackUnorm2x16(weights[2u * i + 1u]);
  float w[4] = float[4](w01.x, w01.y, w23.x, w23.y);
  vec3 o = vec3(0.0);
  for (int s = 0; s < 4; ++s) {
    uint j = min(b[s], max_bone);  // never read outside the palette
    o += w[s] * vec3(dot(palette[3u * j], p), dot(palette[3u * j + 1u], p), dot(palette[3u * j + 2u], p));
  }
  skinned[3u * i] = o.x;
  skinned[3u * i + 1u] = o.y;
  skinned[3u * i + 2u] = o.z;
}
