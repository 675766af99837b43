// The ground and its grid lines: flat, lit by the light, shadowed where SHADOWS is compiled in,
// fogged with camera depth. The plane covers most of the image and llvmpipe pays for every
// per-pixel instruction, varying and uniform read, so the plane's light is folded into constant
// colours on the CPU (its normal is +Z: no per-pixel Blinn-Phong), the fog ramp into the vertex
// shader, and the grid is line geometry, not per-pixel maths. VERTEX_COLOR is 1 for the lines.
uniform vec3 u_fog;
uniform vec3 u_lit;            // the plane's colour, fully lit: base * (ambient + direct)
uniform vec3 u_lit_ambient;    // the plane's colour in shadow: base * ambient
uniform vec3 u_ambient_light;  // ambient * sky (lines)
uniform vec3 u_direct_light;   // diffuse * max(-light_dir.z, 0) * light colour (lines)

in vec3 v_color;
in vec3 v_shadow;
in float v_fog;
out vec4 f_color;

void main() {
#if VERTEX_COLOR
    #if SHADOWS
    vec3 lit = v_color * (u_ambient_light + shadow_factor(v_shadow, 1.0) * u_direct_light);
    #else
    vec3 lit = v_color * (u_ambient_light + u_direct_light);
    #endif
#else
    #if SHADOWS
    vec3 lit = mix(u_lit_ambient, u_lit, shadow_factor(v_shadow, 1.0));
    #else
    vec3 lit = u_lit;
    #endif
#endif
    f_color = vec4(mix(lit, u_fog, clamp(v_fog, 0.0, 1.0)), 1.0);
}
