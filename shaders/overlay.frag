#version 330
// The monitor panel: a premultiplied RGBA texture blended over the window.
uniform sampler2D u_panel;
in vec2 v_uv;
out vec4 f_color;
void main() {
    f_color = texture(u_panel, v_uv);
}
