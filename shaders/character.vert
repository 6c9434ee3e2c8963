#version 330
// Character pass: blended positions+normals from the blend buffer, static vertex colours.
// What is smooth is lit here, per vertex, and interpolated as one colour (v_extra): the cool
// fill and the rim light. The key light's bands and the small hard specular are drawn per pixel
// (character.frag) from n·key and n·half taken here and interpolated, each divided there by
// the length of the interpolated normal: that is the dot product of the per-pixel normalised
// normal with the vertex's key and half vectors, which hardly turn across a triangle a few
// pixels wide. Without the division a highlight a few pixels wide on a curved triangle, which
// peaks between its vertices where no vertex's own n·h reaches, vanishes (the glints on the
// Frog's lids and nostrils). A software rasteriser pays for every interpolated float and every
// operation of every pixel: this costs 3 floats and 3 multiply-adds more than the dots alone,
// and a third of the per-pixel normalising of the normal, the eye ray and the half vector. A back face
// (seen through an open surface) is lit from its side: its fill and rim come from here too
// (TWO_SIDED, set by the renderer when it does not cull: a culled mesh never shows a back face).
// Every output is interpolated linearly in screen space (noperspective): the Frog's triangles are a
// few pixels wide at 720p (median 11 px), where perspective-correct interpolation changes nothing a
// viewer sees, and it costs llvmpipe a multiply per float per pixel and a reciprocal per pixel.
// The specular's mask arrives premultiplied by the highlight's strength (0.28): one multiply fewer a pixel.
in vec3 in_pos;
in vec3 in_nrm;
in vec4 in_color;

uniform mat4 u_view;
uniform mat4 u_proj;
uniform vec3 u_key_dir;      // towards the key light, view space, unit
uniform vec3 u_rim_color;
uniform float u_rim_strength;
uniform float u_flip;        // -1: the picture's top row first in the framebuffer (read back as is)

const vec3 FILL_DIR = vec3(-0.6, -0.2, 0.5) / 0.8062257748;  // normalize(-0.6, -0.2, 0.5)

#if SPEC_MASK
noperspective out vec4 v_albedo;   // sRGB-encoded colour, and the specular's strength: 0.28 × its mask (alpha)
#else
noperspective out vec3 v_albedo;   // sRGB-encoded colour (every alpha is 1: no mask, one float less a pixel)
#endif
noperspective out vec3 v_normal;   // view space (only its interpolated length is used)
noperspective out vec2 v_dots;     // n·key, n·half
noperspective out vec3 v_extra;    // fill + rim, front face
#if TWO_SIDED
noperspective out vec3 v_extra_back;
#endif

vec3 extra(vec3 n, vec3 v) {
    float r = 1.0 - max(dot(n, v), 0.0);
    return in_color.rgb * (0.12 * max(dot(n, FILL_DIR), 0.0)) + (r * r * r * u_rim_strength) * u_rim_color;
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
    v_normal = n;
    v_dots = vec2(dot(n, u_key_dir), dot(n, normalize(u_key_dir + v)));
    v_extra = extra(n, v);
#if TWO_SIDED
    v_extra_back = extra(-n, v);
#endif
    gl_Position = u_proj * p;
    gl_Position.y *= u_flip;
}
