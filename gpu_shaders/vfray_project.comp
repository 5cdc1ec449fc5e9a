#version 430
// VF-Ray-GPU, second kernel (thesis 3.1, "Second Kernel"): one invocation per visible face.
// The face's vertices are projected onto the image, the bounding box of the projection is taken
// (perspective: of the part of the face in front of the eye) and cut into tiles of at most
// TILE_W x TILE_H pixels, the work items (projVisFaces) of the third kernel: one workgroup per
// tile, so that a large face does not hold one workgroup for all its pixels.
layout(local_size_x = 64) in;
#include "vfray_common.glsl"
uniform vec3 uv_to_col;  // pixel coordinates (centres at col + .5) of an image-plane point
uniform vec3 uv_to_row;

vec2 lo_px, hi_px;
// the bounding box's margin in pixels: a pixel whose centre lies within it of the projection is
// tested (the exact test is the third kernel's; the projection here and the pixel's ray there are
// rounded differently, by far less than this). It was 1-2 pixels a side, several times the few
// pixels of a typical face (docs/benchmarks.md, VF-Ray: the visible-set kernel 0.52-0.59x)
#ifndef BOX_MARGIN
#define BOX_MARGIN 0.25
#endif

void add_point(vec2 uv) {
    vec2 p = vec2(dot(vec3(uv, 1.0), uv_to_col), dot(vec3(uv, 1.0), uv_to_row));
    lo_px = min(lo_px, p);
    hi_px = max(hi_px, p);
}

#ifdef PERSPECTIVE
uniform float eye_clip;  // z just in front of the eye (a millionth of the volume's depth range)
void add_view_point(vec3 p) { add_point(p.xy / -p.z); }
// the part of the face in front of the eye (rays only run to t > 0): an edge crossing the clip
// plane ends on it, with z set to the plane exactly so that rounding cannot flip it behind
void add_edge(vec3 p, vec3 q) {
    bool pf = p.z < eye_clip, qf = q.z < eye_clip;
    if (pf) add_view_point(p);
    if (pf != qf) add_view_point(vec3(mix(p.xy, q.xy, (eye_clip - p.z) / (q.z - p.z)), eye_clip));
}
#endif

void main() {
    uint i = global_index();
    if (i >= counters[C_VISIBLE]) return;
    int face_id = floatBitsToInt(vis_faces[i].z_plane.w);
    int tet = face_id >> 2, f = face_id & 3;
    ivec4 tv = tet_vertices(tet);
    vec3 a = view_vertices[tv[f]].xyz;
    vec3 b = view_vertices[tv[(f + 1) & 3]].xyz;
    vec3 c = view_vertices[tv[(f + 2) & 3]].xyz;
    lo_px = vec2(1e30);
    hi_px = vec2(-1e30);
#ifdef PERSPECTIVE
    add_edge(a, b);
    add_edge(b, c);
    add_edge(c, a);
#else
    add_point(a.xy);
    add_point(b.xy);
    add_point(c.xy);
#endif
    if (!(hi_px.x >= lo_px.x)) return;  // nothing in front of the eye
    // pixels whose centres (col + .5) the projection can cover, within BOX_MARGIN
    vec2 lo_c = clamp(ceil(lo_px - 0.5 - BOX_MARGIN), vec2(0.0), vec2(image_size - 1));
    vec2 hi_c = clamp(floor(hi_px - 0.5 + BOX_MARGIN), vec2(-1.0), vec2(image_size - 1));
    if (hi_px.x < 0.0 || hi_px.y < 0.0 || lo_px.x > float(image_size.x) || lo_px.y > float(image_size.y))
        return;
    ivec2 lo = ivec2(lo_c), hi = ivec2(hi_c);
    lo.y = max(lo.y, band_row0);  // the rows of this pass
    hi.y = min(hi.y, band_row0 + band_rows - 1);
    if (hi.x < lo.x || hi.y < lo.y) return;
    ivec2 tiles = (hi - lo) / ivec2(TILE_W, TILE_H) + 1;
    uint n = uint(tiles.x * tiles.y);
    uint base = atomicAdd(counters[C_WORK], n);
    for (int ty = 0; ty < tiles.y; ++ty) {
        for (int tx = 0; tx < tiles.x; ++tx) {
            uint k = base + uint(ty * tiles.x + tx);
            if (k >= work_capacity) return;  // the host sees the count and grows the list
            ivec2 t0 = lo + ivec2(tx * TILE_W, ty * TILE_H);
            ivec2 t1 = min(t0 + ivec2(TILE_W - 1, TILE_H - 1), hi);
            work_items[k] = ivec4(int(i), t0.x | (t0.y << 16), t1.x | (t1.y << 16), 0);
        }
    }
}
