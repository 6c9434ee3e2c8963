#version 330
// Toon shading for cartoon characters: two soft-edged light bands, a cool fill,
// a rim light that separates the silhouette from the background, and a small
// hard specular so eyes and lips read as glossy. The bands are drawn as display levels:
// v_albedo arrives sRGB-encoded (the renderer encodes the mesh's linear vertex colours once,
// on the CPU), so a lit pixel is its colour as shown times the band, with no per-pixel
// transfer function (which cost as much as the background pass on llvmpipe). The fill and
// the rim, smooth, come lit from the vertex shader (v_extra); the bands, which are not, are
// drawn here from the interpolated dot products.
#if SPEC_MASK
in vec4 v_albedo;            // alpha: the specular's mask
#else
in vec3 v_albedo;
#endif
in vec3 v_extra;
#if TWO_SIDED
in vec3 v_extra_back;
#endif
in vec2 v_dots;              // n·key, n·half (character.vert)

out vec4 frag;

float band(float x, float edge, float soft) { return smoothstep(edge - soft, edge + soft, x); }

void main() {
#if TWO_SIDED
    bool front = gl_FrontFacing;  // the back of an open or double-sided surface: lit from its side
    vec2 d = front ? v_dots : -v_dots;
    vec3 extra = front ? v_extra : v_extra_back;
#else
    vec2 d = v_dots;
    vec3 extra = v_extra;
#endif
    float lambert = max(d.x, 0.0);
#if TOON                     // banded toon (the renderer's toon=True), else smooth Lambert
    float light = 0.55 + 0.30 * band(lambert, 0.15, 0.12) + 0.15 * band(lambert, 0.55, 0.15);
#else
    float light = 0.35 + 0.65 * lambert;
#endif
    float x2 = max(d.y, 0.0); x2 *= x2;            // n·h to the 80th by squaring (x^64 · x^16):
    float x16 = x2 * x2; x16 *= x16; x16 *= x16;   // pow() is an exp2 and a log2 per pixel on a
    float x64 = x16 * x16; x64 *= x64;             // software renderer
    float spec = band(x64 * x16, 0.5, 0.08) * 0.28;
#if SPEC_MASK
    spec *= v_albedo.a;
#endif
    frag = vec4(v_albedo.rgb * light + extra + spec, 1.0);
}
