#version 430
// VF-Ray-GPU: an indirect dispatch from a count the kernels before it wrote (one invocation):
// dispatch_mode 0, the visible-set kernel, one workgroup per TILES_PER_GROUP tiles; 1, the
// ray-casting kernel, rays_per_group rays per workgroup (more than 65535 workgroups run as x by
// y: group_index()); 2, the resolve, a workgroup per 64 pixels of a row of the box of the
// pixels with rays, a row of workgroups per row of the box.
layout(local_size_x = 1) in;
#include "vfray_common.glsl"
uniform int dispatch_mode;
uniform uint rays_per_group;

void main() {
    uint groups;
    int at;
    if (dispatch_mode == 0) {
        groups = (min(counters[C_WORK], work_capacity) + uint(TILES_PER_GROUP) - 1u) / uint(TILES_PER_GROUP);
        at = C_TILES;
    } else if (dispatch_mode == 2) {  // the resolve: 64-pixel pieces of the box's rows
        uint w = counters[C_BOX + 2] >= counters[C_BOX] ? counters[C_BOX + 2] - counters[C_BOX] + 1u : 0u;
        uint h = counters[C_BOX + 3] >= counters[C_BOX + 1] ? counters[C_BOX + 3] - counters[C_BOX + 1] + 1u : 0u;
        counters[C_RESOLVE] = (w + 63u) / 64u;
        counters[C_RESOLVE + 1] = h;
        counters[C_RESOLVE + 2] = 1u;
        return;
    } else {
        groups = (min(counters[C_RAYS], ray_capacity) + rays_per_group - 1u) / rays_per_group;
        at = C_CAST;
    }
    counters[at] = min(groups, 65535u);
    counters[at + 1] = (groups + 65534u) / 65535u;
    counters[at + 2] = 1u;
}
