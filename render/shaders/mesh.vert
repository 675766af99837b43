#version 330 core
// Instanced Blinn-Phong meshes. One instance = model matrix, colour, capsule extend.
uniform mat4 u_clip_T_world;
uniform mat4 u_light_T_world;   // light clip space (orthographic), [-1, 1]^3

in vec3 in_position;
in vec3 in_normal;
in float in_end;                // 1 for vertices that move with the capsule's extend
in mat4 i_model;                // world_T_instance
in vec3 i_color;
in float i_extend;

out vec3 v_world;
out vec3 v_normal;
out vec3 v_color;
out vec3 v_shadow;              // shadow-map coordinates in [0, 1]^3

void main() {
    vec4 world = i_model * vec4(in_position + vec3(0.0, 0.0, i_extend * in_end), 1.0);
    mat3 m = mat3(i_model);
    // cofactor matrix = det(m) * inverse-transpose: right for non-uniform scale, no division
    mat3 cof = mat3(cross(m[1], m[2]), cross(m[2], m[0]), cross(m[0], m[1]));
    v_normal = cof * in_normal;
    v_world = world.xyz;
    v_color = i_color;
    v_shadow = (u_light_T_world * world).xyz * 0.5 + 0.5;
    gl_Position = u_clip_T_world * world;
}
