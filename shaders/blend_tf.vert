#version 330
// Sparse Basic Motion blend for GL 3.3 (transform feedback): the same gather as
// blend.comp, with the entries in float textures (no SSBOs before GL 4.3).
// entries: texel (e * S_MAX + j) * 2 + 0 = (dp.xyz, motion id), + 1 = (dn.xyz, 0).
in vec3 in_pos;
in vec3 in_nrm;
in ivec2 in_rows;               // [first entry, end) of this vertex

uniform sampler2D entries;      // RGBA32F
uniform sampler2D params;       // RG32F, K texels: (level, f)
uniform int s_max;
uniform int tex_width;

out vec3 out_pos;
out vec3 out_nrm;

vec4 fetch(sampler2D tex, int i) { return texelFetch(tex, ivec2(i % tex_width, i / tex_width), 0); }

void main() {
    vec3 pos = in_pos;
    vec3 nrm = in_nrm;
    for (int e = in_rows.x; e < in_rows.y; ++e) {
        int base = e * s_max * 2;
        int motion = int(fetch(entries, base).w);
        vec2 p = fetch(params, motion).xy;
        int level = int(p.x);
        if (level < 0) continue;
        float f = p.y;
        int hi = base + level * 2;
        pos += f * fetch(entries, hi).xyz;
        nrm += f * fetch(entries, hi + 1).xyz;
        if (level > 0) {
            pos += (1.0 - f) * fetch(entries, hi - 2).xyz;
            nrm += (1.0 - f) * fetch(entries, hi - 1).xyz;
        }
    }
    out_pos = pos;
    out_nrm = nrm;
}
