#version 410
// The pipeline's floor (bench only): the same points and vertex stage, a geometry stage that
// reads the cell and emits nothing.
layout(points) in;
layout(triangle_strip, max_vertices = 8) out;
uniform mat4 proj;
in Tet {
    vec4 view_s[4];
} tet[];
out vec3 f_segment;
#ifdef PERSPECTIVE
out vec3 f_front;
out vec2 f_back;
#endif
void main() {
    vec4 c = proj * (tet[0].view_s[0] + tet[0].view_s[1] + tet[0].view_s[2] + tet[0].view_s[3]);
    if (c.w < -1e30) {  // never true: keeps the inputs live
        gl_Position = c;
        f_segment = vec3(tet[0].view_s[0].w);
#ifdef PERSPECTIVE
        f_front = vec3(0.0);
        f_back = vec2(1.0);
#endif
        EmitVertex();
    }
}
