#version 430
// VF-Ray-GPU, third kernel, second half (thesis 3.1, "Third Kernel"): one ray per visible-face
// pixel. Each invocation casts RAYS_PER_THREAD consecutive rays of the list (neighbouring pixels
// of one visible face, in raster order: the thesis's small set of pixels per thread), one after
// the other, reusing the faces it created through its computedFaces hash. A ray starts at its
// visible face and walks through conTet until it leaves the mesh, one cell per loop iteration;
// a finished ray makes room for the next one, so the lanes stay busy. A ray that leaves and
// enters again (non-convex meshes) is continued by the visible face it enters through; the
// runs of a pixel are composited in depth order by vfray_resolve.comp.
layout(local_size_x = LOCAL_SIZE) in;
#include "vfray_common.glsl"

void main() {
    uint n_rays = min(counters[C_RAYS], ray_capacity);
    uint next_ray = gl_GlobalInvocationID.x * uint(RAYS_PER_THREAD);
    uint end = min(next_ray + uint(RAYS_PER_THREAD), n_rays);
    clear_cache();
    Walk w;
    Pixel px;
    uint ray = 0u;
    bool casting = false;
    uint cells = 0u, lost = 0u, terminated = 0u;
    while (true) {
        if (!casting) {
            if (next_ray >= end) break;
            ray = next_ray++;
            casting = read_ray(ray, w, px);  // false: a finished run, nothing to cast
            if (!casting) continue;
        }
        bool more = walk_step(w, px);
        bool stuck = more && w.steps >= max_steps;
        if (!more || stuck) {
            ray_rgba[ray] = w.acc;
            cells += w.steps;
            lost += stuck ? 1u : 0u;
            terminated += w.acc.a >= max_opacity ? 1u : 0u;
            casting = false;
        }
    }
    if (cells > 0u) add_cells(cells);
    if (lost > 0u) atomicAdd(counters[C_LOST], lost);
    if (terminated > 0u) atomicAdd(counters[C_TERMINATED], terminated);
}
