#version 430
// VF-Ray-GPU, per frame before stage 1: the vertices in view space (one invocation per vertex),
// with their normalised scalars. Every later kernel reads these same floats, so the orientation
// predicates of an edge give the same answer in every tetrahedron around it.
layout(local_size_x = 64) in;
#include "vfray_common.glsl"
uniform mat4 view;
uniform uint n_vertices;

void main() {
    uint i = global_index();
    if (i >= n_vertices) return;
    vec3 p = vec3(positions[3u * i], positions[3u * i + 1u], positions[3u * i + 2u]);
    view_vertices[i] = vec4((view * vec4(p, 1.0)).xyz, scalars[i]);
}
