#version 430
// VF-Ray-GPU: an indirect dispatch from a count the kernels before it wrote (one invocation):
// dispatch_mode 0, the visible-set kernel, one workgroup per tile; 1, the ray-casting kernel,
// rays_per_group rays per workgroup. More than 65535 workgroups run as x by y (group_index()).
layout(local_size_x = 1) in;
#include "vfray_common.glsl"
uniform int dispatch_mode;
uniform uint rays_per_group;

void main() {
    uint groups;
    int at;
    if (dispatch_mode == 0) {
        groups = min(counters[C_WORK], work_capacity);
        at = C_TILES;
    } else {
        groups = (min(counters[C_RAYS], ray_capacity) + rays_per_group - 1u) / rays_per_group;
        at = C_CAST;
    }
    counters[at] = min(groups, 65535u);
    counters[at + 1] = (groups + 65534u) / 65535u;
    counters[at + 2] = 1u;
}
