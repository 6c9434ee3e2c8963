#version 330
// Sparse Basic Motion blend for GL 3.3 (transform feedback): the same gather as
// blend.comp, with the entries in float textures (no SSBOs before GL 4.3).
// entries: texel e * S_MAX + j = (dp.xyz of level j + 1, motion id); params: texel k =
// (level, f) of motion k. Both are TEX_WIDTH wide, row after row.
// Writes positions as vec4 texels for normals_tf.vert to fetch.
in vec3 in_pos;
in ivec2 in_rows;               // [first entry, end) of this vertex

uniform sampler2D entries;      // RGBA32F
uniform sampler2D params;       // RG32F
uniform int s_max;
uniform int tex_width;

out vec4 out_pos;

vec4 fetch(sampler2D tex, int i) { return texelFetch(tex, ivec2(i % tex_width, i / tex_width), 0); }

void main() {
    vec3 pos = in_pos;
    for (int e = in_rows.x; e < in_rows.y; ++e) {
        int base = e * s_max;
        int motion = int(fetch(entries, base).w);
        vec2 p = fetch(params, motion).xy;
        int level = int(p.x);
        if (level < 0) continue;
        float f = p.y;
        pos += f * fetch(entries, base + level).xyz;
        if (level > 0) pos += (1.0 - f) * fetch(entries, base + level - 1).xyz;
    }
    out_pos = vec4(pos, 1.0);
}
