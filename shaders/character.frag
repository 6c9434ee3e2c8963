#version 330
// Toon shading for cartoon characters: two soft-edged light bands, a cool fill,
// a rim light that separates the silhouette from the background, and a small
// hard specular so eyes and lips read as glossy. The bands are drawn as display levels:
// v_albedo arrives sRGB-encoded (the renderer encodes the mesh's linear vertex colours once,
// on the CPU), so a lit pixel is its colour as shown times the band, with no per-pixel
// transfer function (which cost as much as the background pass on llvmpipe). The fill and
// the rim, smooth, come as strengths from the vertex shader (v_lit): the fill scales the colour
// with the bands, the rim adds RIM (its colour times its strength, a constant the renderer
// defines: a uniform read costs llvmpipe more a pixel). The bands and the specular, which are
// not smooth, are drawn here from the interpolated n·key and n·half over the interpolated
// normal's length (see character.vert).
#if SPEC_MASK
noperspective in vec4 v_albedo;            // alpha: the specular's strength (0.28 × its mask)
#else
noperspective in vec3 v_albedo;
#endif
noperspective in vec4 v_normal;            // xyz: the normal in the key basis, w: n·half
#if TWO_SIDED
noperspective in vec4 v_lit;               // fill, rim (front), fill, rim (back)
#else
noperspective in vec2 v_lit;               // fill, rim
#endif

out vec4 frag;

// a toon band's soft edge, linear: from edge - soft to edge + soft (a smoothstep's cubic costs ~12 %
// of the Frog's 720p frame on llvmpipe with the specular's; no difference a viewer sees)
float band(float x, float edge, float soft) { return clamp((x - (edge - soft)) * (0.5 / soft), 0.0, 1.0); }

// 1/|n| for the interpolated normal's squared length q, to second order about q = 1:
// 1 + (1-q)/2 + 3(1-q)²/8, two multiply-adds where inversesqrt is a square root and a division on
// llvmpipe; off by 3e-4 at q = 0.9 (vertex normals 37° apart), 3e-7 at 0.99 (the Frog's, a few apart)
float inv_length(float q) { return 1.875 + q * (0.375 * q - 1.25); }

void main() {
    vec2 d = v_normal.xw * inv_length(dot(v_normal.xyz, v_normal.xyz));
#if TWO_SIDED
    vec2 lit = v_lit.xy;
    if (!gl_FrontFacing) {   // the back of an open or double-sided surface: lit from its side
        d = -d;
        lit = v_lit.zw;
    }
#else
    vec2 lit = v_lit;
#endif
#if TOON                     // banded toon (the renderer's toon=True), else smooth Lambert
    float light = 0.55 + 0.30 * band(d.x, 0.15, 0.12) + 0.15 * band(d.x, 0.55, 0.15);  // 0 below n·l = 0.03
#else
    float light = 0.35 + 0.65 * max(d.x, 0.0);
#endif
    // the highlight: (n·h)^80 from 0.42 to 0.58 — that is n·h from 0.42^(1/80) to 0.58^(1/80)
    // (x^80 is all but linear over so short a range): no powers per pixel, and a linear ramp over
    // those 0.004 of n·h (a pixel or two of the glint's edge) where a smoothstep's cubic costs more
#if SPEC_MASK
    float strength = v_albedo.a;
#else
    const float strength = 0.28;
#endif
    float spec = clamp((d.y - 0.989214) * 250.0, 0.0, 1.0) * strength;
    frag = vec4(v_albedo.rgb * (light + lit.x) + lit.y * RIM + spec, 1.0);
}
