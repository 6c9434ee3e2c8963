#version 330
// Straight alpha for key+fill: an MSAA resolve over a transparent clear is premultiplied.
uniform sampler2D u_frame;
out vec4 frag;
void main() {
    vec4 c = texelFetch(u_frame, ivec2(gl_FragCoord.xy), 0);
    frag = c.a > 0.0 ? vec4(c.rgb / c.a, c.a) : vec4(0.0);
}
