#version 330
// Toon shading for cartoon characters: two soft-edged light bands, a cool fill,
// a rim light that separates the silhouette from the background, and a small
// hard specular so eyes and lips read as glossy. Colours are linear light (glTF
// vertex colours are); the result is sRGB-encoded for the 8-bit output.
in vec3 v_normal;
in vec3 v_view;
in vec4 v_color;

uniform vec3 u_key_dir;      // towards the key light, view space, unit
uniform vec3 u_rim_color;    // linear
uniform float u_rim_strength;
uniform float u_toon;        // 0 = smooth Lambert, 1 = banded toon

out vec4 frag;

float band(float x, float edge, float soft) { return smoothstep(edge - soft, edge + soft, x); }

vec3 encode_srgb(vec3 c) {   // IEC 61966-2-1
    c = clamp(c, 0.0, 1.0);
    return mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(0.0031308, c));
}

void main() {
    vec3 n = normalize(v_normal);
    if (!gl_FrontFacing) n = -n;  // the back of an open or double-sided surface
    vec3 v = normalize(-v_view);
    float lambert = max(dot(n, u_key_dir), 0.0);
    float toon = 0.55 + 0.30 * band(lambert, 0.15, 0.12) + 0.15 * band(lambert, 0.55, 0.15);
    float smooth_ = 0.35 + 0.65 * lambert;
    float light = mix(smooth_, toon, u_toon);
    float fill = 0.12 * max(dot(n, normalize(vec3(-0.6, -0.2, 0.5))), 0.0);
    // the bands were drawn as display levels: their linear equivalents keep the look
    float lit = pow(light + fill, 2.2);
    vec3 h = normalize(u_key_dir + v);
    float spec = band(pow(max(dot(n, h), 0.0), 80.0), 0.5, 0.08) * 0.06 * v_color.a;
    float rim = pow(1.0 - max(dot(n, v), 0.0), 3.0) * u_rim_strength * 0.2;
    vec3 c = v_color.rgb * lit + spec + rim * u_rim_color;
    frag = vec4(encode_srgb(c), 1.0);
}
