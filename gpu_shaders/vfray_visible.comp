#version 430
// VF-Ray-GPU, third kernel, first half (thesis 3.1, "Third Kernel", Fig. 3.5): one workgroup per
// work item (a tile of one visible face's projection). The visible set -- the tile's pixels
// whose rays cross the face, by the point-inside-triangle test of the orientation predicates --
// is compacted in raster order (a prefix sum in shared memory) and appended to the ray list,
// each ray as its start: the face's tetrahedron, the face in the walk's winding, the depth and
// scalar where the ray crosses it (from the face's z and scalar planes in visFaces). The rays are
// cast by vfray_cast.comp: a visible face covers a few pixels on average (4.6 on the blunt fin
// at 512^2), too few to keep a workgroup's lanes busy, so the casting kernel takes the list in
// runs of consecutive rays.
layout(local_size_x = LOCAL_SIZE) in;
#include "vfray_common.glsl"

const uint TILE_PIXELS = uint(TILE_W * TILE_H);
const uint PER_THREAD = TILE_PIXELS / uint(LOCAL_SIZE);  // <= 32: one bit mask per invocation
shared uint set_count[LOCAL_SIZE];
shared uint set_base;

void main() {
    uint item = gl_WorkGroupID.x;
    if (item >= work_capacity) return;
    uint lid = gl_LocalInvocationID.x;
    ivec4 work = work_items[item];
    VisFace vf = vis_faces[work.x];
    int face_id = floatBitsToInt(vf.z_plane.w);
    int tet = face_id >> 2, f = face_id & 3;
    ivec4 tv = tet_vertices(tet);
    ivec3 ids = ivec3(tv[f], tv[(f + 1) & 3], tv[(f + 2) & 3]);
    vec3 a = view_vertices[ids.x].xyz, b = view_vertices[ids.y].xyz, c = view_vertices[ids.z].xyz;
    int c0 = work.y & 0xFFFF, r0 = work.y >> 16;
    int ncols = (work.z & 0xFFFF) - c0 + 1;
    uint npix = uint(ncols * ((work.z >> 16) - r0 + 1));

    // the visible set, compacted in raster order (a prefix sum in shared memory), and for each of
    // its pixels the ray's start: the entry face in the walk's winding, depth and scalar there
    uint mask = 0u, count = 0u;
    for (uint k = 0u; k < PER_THREAD; ++k) {
        uint j = lid * PER_THREAD + k;
        Pixel px = make_pixel((r0 + int(j) / ncols) * image_size.x + c0 + int(j) % ncols);
        bool oab = orient(a, b, ids.x, ids.y, px.uv);
        bool inside = j < npix && oab == orient(b, c, ids.y, ids.z, px.uv)
                      && oab == orient(c, a, ids.z, ids.x, px.uv);
#ifdef PERSPECTIVE
        inside = inside && dot(vf.z_plane.xyz, vec3(px.uv, 1.0)) > 0.0;  // 1/t > 0: in front
#endif
        mask |= inside ? 1u << k : 0u;
        count += inside ? 1u : 0u;
    }
    set_count[lid] = count;
    barrier();
    uint offset = 0u, total = 0u;
    for (uint i = 0u; i < uint(LOCAL_SIZE); ++i) {
        uint n = set_count[i];
        offset += i < lid ? n : 0u;
        total += n;
    }
    if (lid == 0u) set_base = atomicAdd(counters[C_RAYS], total);
    barrier();
    uint index = set_base + offset;
    vec4 a4 = view_vertices[ids.x], b4 = view_vertices[ids.y], c4 = view_vertices[ids.z];
    for (uint k = 0u; k < PER_THREAD; ++k) {
        if ((mask & (1u << k)) == 0u) continue;
        uint j = lid * PER_THREAD + k;
        Pixel px = make_pixel((r0 + int(j) / ncols) * image_size.x + c0 + int(j) % ncols);
        bool oab = orient(a, b, ids.x, ids.y, px.uv);
        vec2 ts = eval_face(vf.z_plane.xyz, vf.s_plane.xyz, a4, b4, c4, px.uv);
        if (index < ray_capacity) {
            // the other winding: orient(a, c) = orient(c, b) = orient(b, a) = true
            ivec3 slots = (f + (oab ? ivec3(0, 1, 2) : ivec3(0, 2, 1))) & 3;
            write_ray(index, tet, slots, oab ? ids : ids.xzy, ts.x, ts.y, px.index);
        }
        index += 1u;
    }
}
