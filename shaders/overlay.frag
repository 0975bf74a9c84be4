#version 430 core
uniform vec3 overlay_color;
out vec4 color;
void main() { color = vec4(overlay_color, 1.0); }
