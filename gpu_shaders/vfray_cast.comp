#version 430
// VF-Ray-GPU, third kernel, second half (thesis 3.1, "Third Kernel"): one ray per visible-face
// pixel. Each invocation casts RAYS_PER_THREAD rays of the list (neighbouring pixels of a few
// visible faces, in raster order: the thesis's small set of pixels per thread), one after the
// other, reusing the faces it created through its computedFaces hash. A ray starts at its
// visible face and walks through conTet until it leaves the mesh. A ray that leaves and enters
// again (non-convex meshes) is continued by the visible face it enters through; the runs of a
// pixel are composited in depth order by vfray_resolve.comp.
layout(local_size_x = LOCAL_SIZE) in;
#include "vfray_common.glsl"

void main() {
    uint n_rays = min(counters[C_RAYS], ray_capacity);
    // the workgroup's RAYS_PER_THREAD * LOCAL_SIZE consecutive rays, LOCAL_SIZE neighbours at a
    // time: lane i takes rays i, i + LOCAL_SIZE, ... of them, so the lanes walk neighbouring rays
    // in lockstep (similar lengths, the same cells)
    uint first = group_index() * uint(RAYS_PER_THREAD * LOCAL_SIZE);
    uint end = min(first + uint(RAYS_PER_THREAD * LOCAL_SIZE), n_rays);
    clear_cache();
    Walk w;
    Pixel px;
    uint cells = 0u, lost = 0u, terminated = 0u;
    for (uint ray = first + gl_LocalInvocationID.x; ray < end; ray += uint(LOCAL_SIZE)) {
        if (!read_ray(ray, w, px)) continue;  // a finished run (the eye's cell): nothing to cast
#ifdef NEAR_CLIP
        bool more = walk_to_near(w, px);
#else
        bool more = true;
#endif
#ifdef CAST_EMPTY  // bench probe (bench/vfray_bounds.py): the rays read and written, none walked
        more = false;
#endif
        while (more && w.steps < max_steps) more = walk_step(w, px);
        ray_rgba[ray] = w.acc;
        cells += w.steps;
        lost += more ? 1u : 0u;
        terminated += w.acc.a >= max_opacity ? 1u : 0u;
    }
    if (cells > 0u) add_cells(cells);
    if (lost > 0u) atomicAdd(counters[C_LOST], lost);
    if (terminated > 0u) atomicAdd(counters[C_TERMINATED], terminated);
}
