#version 430
// Sparse Basic Motion blend, one invocation per vertex (gather, no atomics).
// For every motion whose support holds this vertex, add (1 - f) * P_level + f * P_(level+1)
// of its cumulative samples (P_0 = 0); inactive motions have level < 0.
layout(local_size_x = 128) in;

layout(std430, binding = 0) readonly buffer Rest { float rest[]; };          // V * 6: pos, normal
layout(std430, binding = 1) readonly buffer RowStart { int row_start[]; };   // V + 1
layout(std430, binding = 2) readonly buffer EntryMotion { int entry_motion[]; };  // E
layout(std430, binding = 3) readonly buffer EntryLevels { float levels[]; }; // E * S_MAX * 6
layout(std430, binding = 4) readonly buffer Params { vec2 params[]; };       // K: (level, f)
layout(std430, binding = 5) writeonly buffer Out { float outv[]; };          // V * 6

uniform int n_vertices;
uniform int s_max;

void main() {
    int v = int(gl_GlobalInvocationID.x);
    if (v >= n_vertices) return;
    float acc[6];
    for (int c = 0; c < 6; ++c) acc[c] = rest[v * 6 + c];
    int e1 = row_start[v + 1];
    for (int e = row_start[v]; e < e1; ++e) {
        vec2 p = params[entry_motion[e]];
        int level = int(p.x);
        if (level < 0) continue;
        float f = p.y;
        int hi = (e * s_max + level) * 6;
        if (level == 0) {
            for (int c = 0; c < 6; ++c) acc[c] += f * levels[hi + c];
        } else {
            int lo = hi - 6;
            for (int c = 0; c < 6; ++c) acc[c] += (1.0 - f) * levels[lo + c] + f * levels[hi + c];
        }
    }
    for (int c = 0; c < 6; ++c) outv[v * 6 + c] = acc[c];
}
