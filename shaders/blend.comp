#version 430
// Sparse Basic Motion blend, one invocation per vertex (gather, no atomics).
// For every motion whose support holds this vertex, add (1 - f) * P_level + f * P_(level+1)
// of its cumulative position samples (P_0 = 0); inactive motions have level < 0.
// Writes positions only: normals.comp recomputes the normals from them.
layout(local_size_x = 128) in;

layout(std430, binding = 0) readonly buffer Rest { float rest[]; };          // V * 6: pos, normal
layout(std430, binding = 1) readonly buffer RowStart { int row_start[]; };   // V + 1
layout(std430, binding = 2) readonly buffer EntryMotion { int entry_motion[]; };  // E
layout(std430, binding = 3) readonly buffer EntryLevels { float levels[]; }; // E * S_MAX * 3
layout(std430, binding = 4) readonly buffer Params { vec2 params[]; };       // K: (level, f)
layout(std430, binding = 5) writeonly buffer Out { float outv[]; };          // V * 6

uniform int n_vertices;
uniform int s_max;

void main() {
    int v = int(gl_GlobalInvocationID.x);
    if (v >= n_vertices) return;
    vec3 acc = vec3(rest[v * 6], rest[v * 6 + 1], rest[v * 6 + 2]);
    int e1 = row_start[v + 1];
    for (int e = row_start[v]; e < e1; ++e) {
        vec2 p = params[entry_motion[e]];
        int level = int(p.x);
        if (level < 0) continue;
        float f = p.y;
        int hi = (e * s_max + level) * 3;
        vec3 upper = vec3(levels[hi], levels[hi + 1], levels[hi + 2]);
        if (level == 0) {
            acc += f * upper;
        } else {
            vec3 lower = vec3(levels[hi - 3], levels[hi - 2], levels[hi - 1]);
            acc += (1.0 - f) * lower + f * upper;
        }
    }
    outv[v * 6] = acc.x;
    outv[v * 6 + 1] = acc.y;
    outv[v * 6 + 2] = acc.z;
}
