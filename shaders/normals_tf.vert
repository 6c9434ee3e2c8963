#version 330
// GL 3.3 second pass (transform feedback into the render buffer): each vertex's blended
// position and the unit area-weighted normal of its faces at the blended positions.
// positions: texel v = blended position of vertex v; adj: texel e = (a, b) corners.
in ivec2 in_adj;                // [first, end) of this vertex's rows in adj
in vec3 in_rest_nrm;

uniform sampler2D positions;    // RGBA32F
uniform isampler2D adj;         // RG32I
uniform int tex_width;

out vec3 out_pos;
out vec3 out_nrm;

ivec2 at(int i) { return ivec2(i % tex_width, i / tex_width); }
vec3 position(int i) { return texelFetch(positions, at(i), 0).xyz; }

void main() {
    vec3 p = position(gl_VertexID);
    vec3 n = vec3(0.0);
    for (int e = in_adj.x; e < in_adj.y; ++e) {
        ivec2 ab = texelFetch(adj, at(e), 0).xy;
        n += cross(position(ab.x) - p, position(ab.y) - p);
    }
    float len = length(n);
    out_pos = p;
    out_nrm = len > 0.0 ? n / len : in_rest_nrm;
}
