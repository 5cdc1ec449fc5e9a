#version 430
// VF-Ray-GPU, after the third kernel: the runs of each pixel (one per entry of its ray into the
// mesh, and the eye's own cell) composited front to back in the order of their entry depths --
// disjoint pieces of one ray, so this is the ray's exact integral for a non-convex mesh. The list
// is short; it is scanned for the next smallest (depth, index) each time, so no count is too
// large. Only the box of the pixels with rays (counters[C_BOX..]: the visible-set kernel's
// tiles, the whole band with the eye inside) is resolved, in 64-pixel pieces of its rows (an
// indirect dispatch, vfray_dispatch.comp mode 2); the host reads back the box's rows and keeps
// the rest of the image transparent. Each pixel's list is emptied again here (heads = -1), so
// the next frame finds it empty without a clear.
layout(local_size_x = 64) in;
#include "vfray_common.glsl"

void main() {
    uint col = counters[C_BOX] + gl_WorkGroupID.x * 64u + gl_LocalInvocationID.x;
    if (col > counters[C_BOX + 2]) return;
    uint p = (counters[C_BOX + 1] + gl_WorkGroupID.y - uint(band_row0)) * uint(image_size.x) + col;  // in the band
    int head = heads[p];
    heads[p] = -1;
    vec4 acc = vec4(0.0);
    if (head >= 0 && rays[2 * head + 1].w < 0) {
        acc = ray_rgba[head];  // one run (every pixel of a convex mesh)
    } else if (head >= 0) {
        float last_t = 0.0;
        int last = -1;
        while (true) {
            int best = -1;
            float best_t = 0.0;
            for (int r = head; r >= 0; r = rays[2 * r + 1].w) {
                float t = intBitsToFloat(rays[2 * r + 1].x);
                bool after = last < 0 || t > last_t || (t == last_t && r > last);
                bool better = best < 0 || t < best_t || (t == best_t && r < best);
                best = after && better ? r : best;
                best_t = after && better ? t : best_t;
            }
            if (best < 0) break;
            composite(acc, ray_rgba[best]);
            last = best;
            last_t = best_t;
        }
    }
    image[p] = acc;
}
