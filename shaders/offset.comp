#version 430
// Rigid pieces (runtime.bound.RigidPlacer): each vertex of a rigid piece gets the displacement of
// its region's best rigid motion this frame, computed on the host; between blend.comp and normals.comp.
layout(local_size_x = 128) in;

layout(std430, binding = 0) readonly buffer Ids { int ids[]; };      // R vertex ids
layout(std430, binding = 1) readonly buffer Disp { float disp[]; };  // R * 3
layout(std430, binding = 5) buffer Out { float outv[]; };            // V * 6

uniform int n_rigid;

void main() {
    int i = int(gl_GlobalInvocationID.x);
    if (i >= n_rigid) return;
    int v = ids[i] * 6;
    outv[v] += disp[i * 3];
    outv[v + 1] += disp[i * 3 + 1];
    outv[v + 2] += disp[i * 3 + 2];
}
