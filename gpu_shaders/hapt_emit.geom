#version 410
// Bench probe only: the emission floor. Same points and vertex stage; the geometry stage skips
// classification and emits the 4 faces of the cell as one 6-vertex strip (4 triangles) with the
// thin-vertex attributes (s, s, 0), so the fragment stage runs on every covered pixel.
layout(points) in;
layout(triangle_strip, max_vertices = 6) out;
uniform mat4 proj;
in Tet {
    vec4 view_s[4];
} tet[];
out vec3 f_segment;
#ifdef PERSPECTIVE
out vec3 f_front;
out vec2 f_back;
#endif
const int STRIP[6] = int[6](0, 1, 2, 3, 0, 1);
void main() {
    for (int k = 0; k < 6; ++k) {
        int i = STRIP[k];
        vec4 clip = proj * vec4(tet[0].view_s[i].xyz, 1.0);
        gl_Position = clip;
        f_segment = vec3(tet[0].view_s[i].w, tet[0].view_s[i].w, 0.0);
#ifdef PERSPECTIVE
        f_front = tet[0].view_s[i].xyz;
        f_back = vec2(tet[0].view_s[i].w, 1.0);
#endif
        EmitVertex();
    }
    EndPrimitive();
}
