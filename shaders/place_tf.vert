#version 330
// GL 3.3 twin of place.comp (transform feedback): every vertex passes its blended position
// through, a surface-bound one (in_bound >= 0, its row) placed on the blended skin
// (runtime.bound), a rigid piece's (in_rigid >= 0) moved by its region's rigid motion (computed on
// the host). Textures are tex_width wide, row after row:
// ints  (R32I)    : [tri_corner 3P][corners C][corner_start C+1][corner_faces 3 Sum]
// coefs (RGBA32F) : texel i = bary of row i, texel P + i = its offset's coefficients
// rest_place      : texel i = p'(rest) of row i (init == 1 writes p' itself, to read back)
in int in_bound;
in int in_rigid;                // >= 0: a rigid piece's vertex, its row in `rigid`

uniform sampler2D positions;    // RGBA32F: texel v = blended position of vertex v
uniform isampler2D ints;
uniform sampler2D coefs;
uniform sampler2D rest_place;
uniform sampler2D rigid;        // RGBA32F: texel i = this frame's displacement of rigid row i
uniform int tex_width;
uniform int n_bound;
uniform int corners_at;
uniform int start_at;
uniform int faces_at;
uniform int init;

out vec4 out_pos;

ivec2 at(int i) { return ivec2(i % tex_width, i / tex_width); }
vec3 position(int i) { return texelFetch(positions, at(i), 0).xyz; }
int word(int i) { return texelFetch(ints, at(i), 0).x; }
vec3 unit(vec3 a) { float l = length(a); return l > 0.0 ? a / l : a; }

vec3 corner_normal(int c) {
    vec3 n = vec3(0.0);
    int e1 = word(start_at + c + 1);
    for (int e = word(start_at + c); e < e1; ++e) {
        int f = faces_at + e * 3;
        vec3 a = position(word(f));
        n += cross(position(word(f + 1)) - a, position(word(f + 2)) - a);
    }
    return n;
}

void main() {
    vec3 pos = position(gl_VertexID);
    int i = in_bound;
    if (i >= 0) {
        ivec3 k = ivec3(word(i * 3), word(i * 3 + 1), word(i * 3 + 2));
        vec3 beta = texelFetch(coefs, at(i), 0).xyz;
        vec3 o = texelFetch(coefs, at(n_bound + i), 0).xyz;
        vec3 n = unit(beta.x * corner_normal(k.x) + beta.y * corner_normal(k.y) + beta.z * corner_normal(k.z));
        vec3 a = position(word(corners_at + k.x));
        vec3 b = position(word(corners_at + k.y));
        vec3 c = position(word(corners_at + k.z));
        vec3 q = beta.x * a + beta.y * b + beta.z * c;
        vec3 edge = b - a;
        vec3 e1 = unit(edge - dot(edge, n) * n);
        vec3 e2 = cross(n, e1);
        vec3 p = q + o.x * e1 + o.y * e2 + o.z * n;
        pos = init == 1 ? p : pos + (p - texelFetch(rest_place, at(i), 0).xyz);
    }
    if (in_rigid >= 0) pos += texelFetch(rigid, at(in_rigid), 0).xyz;
    out_pos = vec4(pos, 1.0);
}
