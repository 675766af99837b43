uniform vec4 u_material;        // ambient, diffuse, specular, shininess
uniform bool u_unlit;

in vec3 v_world;
in vec3 v_normal;
in vec3 v_color;
in vec3 v_shadow;
out vec4 f_color;

void main() {
    if (u_unlit) {
        f_color = vec4(v_color, 1.0);
        return;
    }
    vec3 n = normalize(v_normal);
    f_color = vec4(blinn_phong(v_color, n, v_world, v_shadow, u_material), 1.0);
}
