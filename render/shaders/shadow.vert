#version 330 core
// Depth-only pass from the light.
uniform mat4 u_light_T_world;
in vec3 in_position;
in float in_end;
in mat4 i_model;
in float i_extend;

void main() {
    gl_Position = u_light_T_world * (i_model * vec4(in_position + vec3(0.0, 0.0, i_extend * in_end), 1.0));
}
