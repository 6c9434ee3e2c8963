#version 330
// The last pass. The character was drawn premultiplied over a transparent clear, maybe
// supersampled and/or multisampled; here an area (box) filter brings it to the output
// size: each output pixel averages the render texels under its footprint, weighted by
// how much of each it covers (a plain copy at 1x, an exact 2x2 box at 4x; at 2x, 2-3
// texels a side, so an edge that falls between texel rows is still seen as partial
// coverage by the pixel whose footprint holds it). Then either
//   MODE 0: key+fill: straight colour and alpha (un-premultiplied),
//   MODE 1: over the studio gradient, or
//   MODE 2: over a background plate (output resolution, uploaded in the framebuffer's row order).
// TOP_FIRST 1: the framebuffer's first row is the picture's top (the renderer's top_first).
// MODE, TAPS and TOP_FIRST are set by the renderer before compiling, so each variant runs only its path.
// BACKGROUND_ONLY 1: the variant that draws just the background (the renderer draws it once and
// copies it under each frame that has nothing to filter).
// TOP and BOTTOM (mode 1's gradient, sRGB-encoded) are constants the renderer defines: a uniform
// read costs llvmpipe more a pixel.
// Compositing here, at output resolution, is what a keyer does with the key+fill frames,
// so an opaque frame equals the keyed composite over the same background.
in vec2 v_uv;
uniform sampler2D u_frame;   // premultiplied RGBA, render resolution (texelFetch only)
uniform sampler2D u_plate;   // mode 2
uniform vec2 u_scale;        // render size / output size, per axis
out vec4 frag;

vec3 studio(vec2 uv) {
#if TOP_FIRST
    uv.y = 1.0 - uv.y;
#endif
    float r = length(uv - vec2(0.5, 0.55));
    return mix(BOTTOM, TOP, uv.y) * (1.0 - 0.35 * r * r);
}

// TAPS (texels a footprint can touch per axis) is a constant, so these loops unroll: a
// software rasteriser runs them in lockstep over a quad.
vec4 area_filter(ivec2 px) {
#if TAPS == 1
    return texelFetch(u_frame, px, 0);
#else
    vec2 lo = vec2(px) * u_scale;           // footprint [lo, hi) in render texels
    vec2 hi = lo + u_scale;
    ivec2 t0 = ivec2(floor(lo));
    ivec2 top = textureSize(u_frame, 0) - 1;
    vec4 sum = vec4(0.0);
    for (int j = 0; j < TAPS; ++j) {
        float y = float(t0.y + j);
        float wy = max(min(hi.y, y + 1.0) - max(lo.y, y), 0.0);
        for (int i = 0; i < TAPS; ++i) {
            float x = float(t0.x + i);
            float wx = max(min(hi.x, x + 1.0) - max(lo.x, x), 0.0);
            sum += (wx * wy) * texelFetch(u_frame, min(ivec2(t0.x + i, t0.y + j), top), 0);
        }
    }
    return sum / (u_scale.x * u_scale.y);
#endif
}

void main() {
#if BACKGROUND_ONLY
#if MODE == 1
    frag = vec4(studio(v_uv), 1.0);
#else
    frag = vec4(texelFetch(u_plate, ivec2(gl_FragCoord.xy), 0).rgb, 1.0);
#endif
    return;
#endif
    vec4 c = area_filter(ivec2(gl_FragCoord.xy));
#if MODE == 0
    frag = c.a > 0.0 ? vec4(c.rgb / c.a, c.a) : vec4(0.0);
#elif MODE == 1
    frag = vec4(c.rgb + (1.0 - c.a) * studio(v_uv), 1.0);
#else
    frag = vec4(c.rgb + (1.0 - c.a) * texelFetch(u_plate, ivec2(gl_FragCoord.xy), 0).rgb, 1.0);
#endif
}
