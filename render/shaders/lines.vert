#version 330 core
uniform mat4 u_clip_T_world;
in vec3 in_position;
in vec3 in_color;
out vec3 v_color;
void main() {
    v_color = in_color;
    gl_Position = u_clip_T_world * vec4(in_position, 1.0);
}
