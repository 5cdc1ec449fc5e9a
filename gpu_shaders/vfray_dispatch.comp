#version 430
// VF-Ray-GPU: the indirect dispatch of the ray-casting kernel from the number of rays in the
// list (one invocation).
layout(local_size_x = 1) in;
#include "vfray_common.glsl"
uniform uint rays_per_group;

void main() {
    uint n = min(counters[C_RAYS], ray_capacity);
    counters[C_CAST] = (n + rays_per_group - 1u) / rays_per_group;
    counters[C_CAST + 1] = 1u;
    counters[C_CAST + 2] = 1u;
}
