#version 430
// Unit area-weighted vertex normals of the blended positions (the second pass after
// blend.comp, behind a shader-storage barrier). Per vertex, the other two corners of
// each face around it, in the face's order: (a - v) x (b - v) is that face's area normal.
layout(local_size_x = 128) in;

layout(std430, binding = 0) readonly buffer Rest { float rest[]; };        // V * 6
layout(std430, binding = 1) readonly buffer AdjStart { int adj_start[]; }; // V + 1
layout(std430, binding = 2) readonly buffer Adj { ivec2 adj[]; };          // 3F
layout(std430, binding = 5) buffer Out { float outv[]; };                  // V * 6: reads pos, writes normal

uniform int n_vertices;

vec3 position(int i) { return vec3(outv[i * 6], outv[i * 6 + 1], outv[i * 6 + 2]); }

void main() {
    int v = int(gl_GlobalInvocationID.x);
    if (v >= n_vertices) return;
    vec3 p = position(v);
    vec3 n = vec3(0.0);
    int e1 = adj_start[v + 1];
    for (int e = adj_start[v]; e < e1; ++e) {
        ivec2 ab = adj[e];
        n += cross(position(ab.x) - p, position(ab.y) - p);
    }
    float len = length(n);
    // a vertex whose faces all collapsed keeps its rest normal
    n = len > 0.0 ? n / len : vec3(rest[v * 6 + 3], rest[v * 6 + 4], rest[v * 6 + 5]);
    outv[v * 6 + 3] = n.x;
    outv[v * 6 + 4] = n.y;
    outv[v * 6 + 5] = n.z;
}
