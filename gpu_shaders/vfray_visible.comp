#version 430
// VF-Ray-GPU, third kernel, first half (thesis 3.1, "Third Kernel", Fig. 3.5): one workgroup per
// TILES_PER_GROUP work items (tiles of visible faces' projections), taken one after the other. The visible set -- the tile's pixels
// whose rays cross the face, by the point-inside-triangle test of the orientation predicates --
// joins the ray list, each ray as its start: the face's tetrahedron, the face in the walk's
// winding, the depth and scalar where the ray crosses it (from the face's z and scalar planes
// in visFaces). No shared memory: a barrier costs a software rasteriser a coroutine switch.
// The rays are cast by vfray_cast.comp: a visible face covers a few pixels on average (4.6 on
// the blunt fin at 512^2), too few to keep a workgroup's lanes busy, so the casting kernel takes
// the list in runs of consecutive rays.
layout(local_size_x = LOCAL_SIZE) in;
#include "vfray_common.glsl"

const uint TILE_PIXELS = uint(TILE_W * TILE_H);
const uint PER_THREAD = TILE_PIXELS / uint(LOCAL_SIZE);  // <= 32: one bit mask per invocation

void visible_set(uint item) {
    uint lid = gl_LocalInvocationID.x;
    ivec4 work = work_items[item];
    VisFace vf = vis_faces[work.x];
    int face_id = floatBitsToInt(vf.z_plane.w);
    int tet = face_id >> 2, f = face_id & 3;
    ivec4 tv = tet_vertices(tet);
    ivec3 ids = ivec3(tv[f], tv[(f + 1) & 3], tv[(f + 2) & 3]);
    vec4 a = view_vertices[ids.x], b = view_vertices[ids.y], c = view_vertices[ids.z];
    int c0 = work.y & 0xFFFF, r0 = work.y >> 16;
    int ncols = (work.z & 0xFFFF) - c0 + 1;
    uint npix = uint(ncols * ((work.z >> 16) - r0 + 1));

    // the visible set: the lanes test neighbouring pixels (pixel k * LOCAL_SIZE + lane, raster
    // order in the tile); a bit per pixel whose ray crosses the face, and its winding
    uint inside_bits = 0u, winding_bits = 0u;
    for (uint k = 0u; k < PER_THREAD; ++k) {
        uint j = k * uint(LOCAL_SIZE) + lid;
        if (j >= npix) break;
        Pixel px = make_pixel((r0 + int(j) / ncols) * image_size.x + c0 + int(j) % ncols);
        bool oab = orient(a.xyz, b.xyz, ids.x, ids.y, px.uv);
        bool inside = oab == orient(b.xyz, c.xyz, ids.y, ids.z, px.uv)
                      && oab == orient(c.xyz, a.xyz, ids.z, ids.x, px.uv);
#ifdef PERSPECTIVE
        inside = inside && dot(vf.z_plane.xyz, vec3(px.uv, 1.0)) > 0.0;  // 1/t > 0: in front
#endif
        inside_bits |= inside ? 1u << k : 0u;
        winding_bits |= oab ? 1u << k : 0u;
    }
    if (inside_bits == 0u) return;
    // the box of the pixels with rays, for the resolve (the tile's bounds: a superset)
    atomicMin(counters[C_BOX], uint(c0));
    atomicMin(counters[C_BOX + 1], uint(r0));
    atomicMax(counters[C_BOX + 2], uint(work.z & 0xFFFF));
    atomicMax(counters[C_BOX + 3], uint(work.z >> 16));
    // each ray's start: the entry face in the walk's winding (the other winding: orient(a, c) =
    // orient(c, b) = orient(b, a) = true), depth and scalar from the face's z and scalar planes
    uint index = atomicAdd(counters[C_RAYS], uint(bitCount(inside_bits)));
    while (inside_bits != 0u) {
        int k = findLSB(inside_bits);
        inside_bits &= inside_bits - 1u;
        uint j = uint(k) * uint(LOCAL_SIZE) + lid;
        Pixel px = make_pixel((r0 + int(j) / ncols) * image_size.x + c0 + int(j) % ncols);
        bool oab = (winding_bits & (1u << k)) != 0u;
        vec2 ts = eval_face(vf.z_plane.xyz, vf.s_plane.xyz, a, b, c, px.uv);
        if (index < ray_capacity)
            write_ray(index, tet, (f + (oab ? ivec3(0, 1, 2) : ivec3(0, 2, 1))) & 3,
                      oab ? ids : ids.xzy, ts.x, ts.y, px.index);
        index += 1u;
    }
}

// TILES_PER_GROUP consecutive tiles per workgroup, one after the other: most tiles hold a few
// pixels (a visible face covers 4.6 on the blunt fin at 512^2), and a workgroup costs a software
// rasteriser a call of its own
void main() {
    uint first = group_index() * uint(TILES_PER_GROUP);
    uint end = min(first + uint(TILES_PER_GROUP), min(counters[C_WORK], work_capacity));
    for (uint item = first; item < end; ++item) visible_set(item);
}
