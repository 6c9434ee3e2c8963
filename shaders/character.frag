#version 330
// Toon shading for cartoon characters: two soft-edged light bands, a cool fill,
// a rim light that separates the silhouette from the background, and a small
// hard specular so eyes and lips read as glossy. The bands are drawn as display levels:
// v_albedo arrives sRGB-encoded (the renderer encodes the mesh's linear vertex colours once,
// on the CPU), so a lit pixel is its colour as shown times the band, with no per-pixel
// transfer function (which cost as much as the background pass on llvmpipe). The fill and
// the rim, smooth, come lit from the vertex shader (v_extra); the bands and the specular,
// which are not, are drawn here from the interpolated n·key and n·half over the interpolated
// normal's length (see character.vert).
#if SPEC_MASK
in vec4 v_albedo;            // alpha: the specular's mask
#else
in vec3 v_albedo;
#endif
in vec3 v_normal;
in vec2 v_dots;
in vec3 v_extra;
#if TWO_SIDED
in vec3 v_extra_back;
#endif

out vec4 frag;

float band(float x, float edge, float soft) { return smoothstep(edge - soft, edge + soft, x); }

void main() {
    vec2 d = v_dots * inversesqrt(dot(v_normal, v_normal));
#if TWO_SIDED
    vec3 extra = v_extra;
    if (!gl_FrontFacing) {   // the back of an open or double-sided surface: lit from its side
        d = -d;
        extra = v_extra_back;
    }
#else
    vec3 extra = v_extra;
#endif
    float lambert = max(d.x, 0.0);
#if TOON                     // banded toon (the renderer's toon=True), else smooth Lambert
    float light = 0.55 + 0.30 * band(lambert, 0.15, 0.12) + 0.15 * band(lambert, 0.55, 0.15);
#else
    float light = 0.35 + 0.65 * lambert;
#endif
    float x2 = max(d.y, 0.0); x2 *= x2;            // n·h to the 80th by squaring
    float x16 = x2 * x2; x16 *= x16; x16 *= x16;   // (x^64 · x^16): pow() is an exp2 and a log2 per
    float x64 = x16 * x16; x64 *= x64;             // pixel on a software renderer
    float spec = band(x64 * x16, 0.5, 0.08) * 0.28;
#if SPEC_MASK
    spec *= v_albedo.a;
#endif
    frag = vec4(v_albedo.rgb * light + extra + spec, 1.0);
}
