#version 330 core
// The ground plane and its grid lines: points of z = 0 (with a colour each, used by the lines).
uniform mat4 u_clip_T_world;
uniform mat4 u_light_T_world;
uniform vec4 u_fog_z;           // row 3 of camera_T_world, scaled so that dot(u_fog_z, p) is 0 where
                                // the fog starts and 1 where it is complete
in vec2 in_position;            // metres, on z = 0
in vec3 in_color;
out vec3 v_color;
out vec3 v_shadow;
out float v_fog;                // affine in the world point, so interpolated exactly; clamped per pixel

void main() {
    vec4 world = vec4(in_position, 0.0, 1.0);
    v_color = in_color;
    v_shadow = (u_light_T_world * world).xyz * 0.5 + 0.5;
    v_fog = dot(u_fog_z, world);
    gl_Position = u_clip_T_world * world;
}
