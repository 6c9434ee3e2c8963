#version 330
// Character pass: blended positions+normals from the blend buffer, static vertex colours.
in vec3 in_pos;
in vec3 in_nrm;
in vec4 in_color;

uniform mat4 u_view;
uniform mat4 u_proj;

out vec3 v_normal;   // view space
out vec3 v_view;     // view space position
out vec4 v_color;

void main() {
    vec4 p = u_view * vec4(in_pos, 1.0);
    v_view = p.xyz;
    v_normal = mat3(u_view) * in_nrm;   // the view matrix is a rigid motion: no inverse-transpose
    v_color = in_color;
    gl_Position = u_proj * p;
}
