// Shared by mesh.frag and ground.frag (prepended by the renderer).
uniform vec3 u_light_dir;       // the direction the light travels, unit, world
uniform vec3 u_light_color;
uniform vec3 u_sky;
uniform vec3 u_ground_ambient;
uniform vec3 u_eye;             // camera position, world
uniform sampler2DShadow u_shadow_map;
uniform float u_shadow_bias;

// SHADOWS is #defined by the renderer: llvmpipe evaluates both sides of a branch, so shadow-map
// taps are compiled out of the programs that do not need them rather than skipped at run time.
float shadow_factor(vec3 s, float ndl) {
#if SHADOWS
    if (any(lessThan(s.xy, vec2(0.0))) || any(greaterThan(s.xy, vec2(1.0)))) {
        return 1.0;
    }
    float ref = min(s.z, 1.0) - u_shadow_bias * (1.0 + 3.0 * (1.0 - ndl));
    // one bilinear comparison tap = a 2x2 percentage-closer filter (the map is fitted tightly
    // around the figures, a few millimetres per texel; more taps cost more than they show)
    return texture(u_shadow_map, vec3(s.xy, ref));
#else
    return 1.0;
#endif
}

vec3 blinn_phong(vec3 base, vec3 n, vec3 world, vec3 s, vec4 material) {
    vec3 l = -u_light_dir;
    vec3 v = normalize(u_eye - world);
    float ndl = max(dot(n, l), 0.0);
    float sh = ndl > 0.0 ? shadow_factor(s, ndl) : 0.0;
    vec3 hemi = mix(u_ground_ambient, u_sky, 0.5 + 0.5 * n.z);
    vec3 h = normalize(l + v);
    float spec = ndl > 0.0 ? pow(max(dot(n, h), 0.0), material.w) : 0.0;
    return base * (material.x * hemi + material.y * ndl * sh * u_light_color)
         + material.z * spec * sh * u_light_color;
}
