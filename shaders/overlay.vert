#version 330
// A screen-space rectangle for the show monitor: u_rect = (x0, y0, x1, y1) in clip space.
uniform vec4 u_rect;
out vec2 v_uv;
const vec2 CORNERS[6] = vec2[6](vec2(0.0, 0.0), vec2(1.0, 0.0), vec2(1.0, 1.0),
                                vec2(0.0, 0.0), vec2(1.0, 1.0), vec2(0.0, 1.0));
void main() {
    vec2 c = CORNERS[gl_VertexID];
    v_uv = vec2(c.x, 1.0 - c.y);  // the panel image's first row is its top
    gl_Position = vec4(mix(u_rect.xy, u_rect.zw, c), 0.0, 1.0);
}
