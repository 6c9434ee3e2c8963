#version 330
in vec2 v_uv;
uniform vec3 u_top;
uniform vec3 u_bottom;
out vec4 frag;
void main() {
    float r = length(v_uv - vec2(0.5, 0.55));
    vec3 c = mix(u_bottom, u_top, v_uv.y) * (1.0 - 0.35 * r * r);
    frag = vec4(c, 1.0);
}
