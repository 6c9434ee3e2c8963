#version 330
// Character pass: blended positions+normals from the blend buffer, static vertex colours.
// What is smooth is lit here, per vertex, and interpolated as two scalars (v_lit): the cool
// fill's strength, which the fragment shader multiplies by the colour it already has, and the
// rim light's, whose colour is a constant there. The key light's bands and the small hard
// specular are drawn per pixel (character.frag) from n·key and n·half, each divided there by
// the length of the interpolated normal: that is the dot product of the per-pixel normalised
// normal with the vertex's key and half vectors, which hardly turn across a triangle a few
// pixels wide. Without the division a highlight a few pixels wide on a curved triangle, which
// peaks between its vertices where no vertex's own n·h reaches, vanishes (the glints on the
// Frog's lids and nostrils). The normal is interpolated in the key light's basis (u_key_basis:
// the key direction, then any two axes square to it and each other), so its first component is
// n·key itself and its length is the normal's: n·key costs no float of its own. A software
// rasteriser pays for every interpolated float of every pixel (and of every triangle's setup):
// this layout interpolates 10 (the colour and the specular's mask, the normal, n·half, fill, rim)
// where colour, normal, both dots and a fill + rim colour took 12. A back face (seen through an
// open surface) is lit from its side: its fill and rim come from here too (TWO_SIDED, set by the
// renderer when it does not cull: a culled mesh never shows a back face).
// Every output is interpolated linearly in screen space (noperspective): the Frog's triangles are a
// few pixels wide at 720p (median 11 px), where perspective-correct interpolation changes nothing a
// viewer sees, and it costs llvmpipe a multiply per float per pixel and a reciprocal per pixel.
// The specular's mask arrives premultiplied by the highlight's strength (0.28): one multiply fewer a pixel.
in vec3 in_pos;
in vec3 in_nrm;
in vec4 in_color;

uniform mat4 u_view;
uniform mat4 u_proj;
uniform mat3 u_key_basis;    // columns: towards the key light (view space, unit), two more axes square to it
uniform float u_flip;        // -1: the picture's top row first in the framebuffer (read back as is)

const vec3 FILL_DIR = vec3(-0.6, -0.2, 0.5) / 0.8062257748;  // normalize(-0.6, -0.2, 0.5)

#if SPEC_MASK
noperspective out vec4 v_albedo;   // sRGB-encoded colour, and the specular's strength: 0.28 × its mask (alpha)
#else
noperspective out vec3 v_albedo;   // sRGB-encoded colour (every alpha is 1: no mask, one float less a pixel)
#endif
noperspective out vec4 v_normal;   // xyz: the normal in the key basis (x: n·key), w: n·half
#if TWO_SIDED
noperspective out vec4 v_lit;      // the fill's and the rim's strength, front face, then back face
#else
noperspective out vec2 v_lit;      // the fill's and the rim's strength
#endif

vec2 lit(vec3 n, vec3 v) {
    float r = 1.0 - max(dot(n, v), 0.0);
    return vec2(0.12 * max(dot(n, FILL_DIR), 0.0), r * r * r);
}

void main() {
    vec4 p = u_view * vec4(in_pos, 1.0);
    vec3 n = normalize(mat3(u_view) * in_nrm);   // the view matrix is a rigid motion: no inverse-transpose
    vec3 v = normalize(-p.xyz);
#if SPEC_MASK
    v_albedo = vec4(in_color.rgb, 0.28 * in_color.a);
#else
    v_albedo = in_color.rgb;
#endif
    v_normal = vec4(n * u_key_basis, dot(n, normalize(u_key_basis[0] + v)));
#if TWO_SIDED
    v_lit = vec4(lit(n, v), lit(-n, v));
#else
    v_lit = lit(n, v);
#endif
    gl_Position = u_proj * p;
    gl_Position.y *= u_flip;
}
