#version 430
// Surface-bound vertices placed on the blended skin (runtime.bound), the pass between
// blend.comp and normals.comp, one invocation per bound vertex. Bound vertices are never
// corners of the skin faces they read, so reads and writes of Out do not overlap.
// ints  : [vertex P][tri_corner 3P][corners C][corner_start C+1][corner_faces 3 Sum]
// coefs : [bary 3P][local 3P];  rest_place: p'(rest) per vertex (written when init == 1)
layout(local_size_x = 128) in;

layout(std430, binding = 0) readonly buffer Ints { int ints[]; };
layout(std430, binding = 1) readonly buffer Coefs { float coefs[]; };
layout(std430, binding = 2) buffer RestPlace { float rest_place[]; };
layout(std430, binding = 5) buffer Out { float outv[]; };  // V * 6: reads skin, writes bound positions

uniform int n_bound;
uniform int corners_at;
uniform int start_at;
uniform int faces_at;
uniform int init;

vec3 position(int i) { return vec3(outv[i * 6], outv[i * 6 + 1], outv[i * 6 + 2]); }

vec3 unit(vec3 a) { float l = length(a); return l > 0.0 ? a / l : a; }

vec3 corner_normal(int c) {
    vec3 n = vec3(0.0);
    int e1 = ints[start_at + c + 1];
    for (int e = ints[start_at + c]; e < e1; ++e) {
        int f = faces_at + e * 3;
        vec3 a = position(ints[f]);
        n += cross(position(ints[f + 1]) - a, position(ints[f + 2]) - a);
    }
    return n;
}

void main() {
    int i = int(gl_GlobalInvocationID.x);
    if (i >= n_bound) return;
    ivec3 k = ivec3(ints[n_bound + i * 3], ints[n_bound + i * 3 + 1], ints[n_bound + i * 3 + 2]);
    vec3 beta = vec3(coefs[i * 3], coefs[i * 3 + 1], coefs[i * 3 + 2]);
    vec3 o = vec3(coefs[(n_bound + i) * 3], coefs[(n_bound + i) * 3 + 1], coefs[(n_bound + i) * 3 + 2]);
    vec3 n = unit(beta.x * corner_normal(k.x) + beta.y * corner_normal(k.y) + beta.z * corner_normal(k.z));
    vec3 a = position(ints[corners_at + k.x]);
    vec3 b = position(ints[corners_at + k.y]);
    vec3 c = position(ints[corners_at + k.z]);
    vec3 q = beta.x * a + beta.y * b + beta.z * c;
    vec3 edge = b - a;
    vec3 e1 = unit(edge - dot(edge, n) * n);
    vec3 e2 = cross(n, e1);
    vec3 p = q + o.x * e1 + o.y * e2 + o.z * n;
    if (init == 1) {
        rest_place[i * 3] = p.x;
        rest_place[i * 3 + 1] = p.y;
        rest_place[i * 3 + 2] = p.z;
        return;
    }
    int v = ints[i] * 6;
    vec3 r = vec3(rest_place[i * 3], rest_place[i * 3 + 1], rest_place[i * 3 + 2]);
    outv[v] += p.x - r.x;
    outv[v + 1] += p.y - r.y;
    outv[v + 2] += p.z - r.z;
}
