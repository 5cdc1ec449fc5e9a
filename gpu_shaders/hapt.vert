#version 410
// HAPT vertex stage (thesis 3.4, "Projection"): one point primitive per sorted tetrahedron.
// The four vertices (position xyz, normalised scalar w) arrive either as four vec4 vertex
// attributes of the point (FETCH_SSBO undefined) or as four vertex indices into a resident
// vertex storage buffer (FETCH_SSBO defined). They are transformed to view space here and
// handed to the geometry stage (16 floats per cell: the geometry stage applies the projection,
// which halves what the vertex stage writes and the geometry stage reads).
uniform mat4 view;

#ifdef FETCH_SSBO
layout(std430, binding = 0) readonly buffer Vertices { vec4 vertices[]; };
in ivec4 in_index;
#else
in vec4 in_v0;
in vec4 in_v1;
in vec4 in_v2;
in vec4 in_v3;
#endif

out Tet {
    vec4 view_s[4];  // view-space xyz, scalar in w
} tet;

void main() {
    vec4 v[4];
#ifdef FETCH_SSBO
    v[0] = vertices[in_index.x];
    v[1] = vertices[in_index.y];
    v[2] = vertices[in_index.z];
    v[3] = vertices[in_index.w];
#else
    v[0] = in_v0; v[1] = in_v1; v[2] = in_v2; v[3] = in_v3;
#endif
    for (int i = 0; i < 4; ++i) {
        tet.view_s[i] = vec4((view * vec4(v[i].xyz, 1.0)).xyz, v[i].w);
    }
    gl_Position = vec4(tet.view_s[0].xyz, 1.0);
}
