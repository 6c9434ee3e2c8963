#version 330
// Toon shading for cartoon characters: two soft-edged light bands, a cool fill,
// a rim light that separates the silhouette from the background, and a small
// hard specular so eyes and lips read as glossy. The bands are drawn as display levels:
// v_color arrives sRGB-encoded (the renderer encodes the mesh's linear vertex colours once,
// on the CPU), so a lit pixel is its colour as shown times the band, with no per-pixel
// transfer function (which cost as much as the background pass on llvmpipe).
in vec3 v_normal;
in vec3 v_view;
in vec4 v_color;

uniform vec3 u_key_dir;      // towards the key light, view space, unit
uniform vec3 u_rim_color;
uniform float u_rim_strength;
uniform float u_toon;        // 0 = smooth Lambert, 1 = banded toon

out vec4 frag;

float band(float x, float edge, float soft) { return smoothstep(edge - soft, edge + soft, x); }

void main() {
    vec3 n = normalize(v_normal);
    if (!gl_FrontFacing) n = -n;  // the back of an open or double-sided surface
    vec3 v = normalize(-v_view);
    float lambert = max(dot(n, u_key_dir), 0.0);
    float toon = 0.55 + 0.30 * band(lambert, 0.15, 0.12) + 0.15 * band(lambert, 0.55, 0.15);
    float smooth_ = 0.35 + 0.65 * lambert;
    float light = mix(smooth_, toon, u_toon);
    float fill = 0.12 * max(dot(n, normalize(vec3(-0.6, -0.2, 0.5))), 0.0);
    vec3 h = normalize(u_key_dir + v);
    float spec = band(pow(max(dot(n, h), 0.0), 80.0), 0.5, 0.08) * 0.28 * v_color.a;
    float rim = pow(1.0 - max(dot(n, v), 0.0), 3.0) * u_rim_strength;
    vec3 albedo = v_color.rgb;
    vec3 c = albedo * (light + fill) + spec + rim * u_rim_color;
    frag = vec4(c, 1.0);
}
