#version 410
// RPTINT vertex stage (thesis 3.2 "Vertex and Fragment Shaders", Fig. 3.7-3.8): the cells of a
// regular grid are positioned here from their three integer indices; nothing per cell or per
// tetrahedron is stored. One instanced, indexed draw per box of cells: the vertex's cell is
// (gl_InstanceID * cells_per_instance + index / VERTS_PER_CELL)-th in the box's traversal
// order (k outer, i inner; per axis `box_split` cells ascending from box_lo, the rest
// descending from the top: core/render/rptint_order.py), its role index % VERTS_PER_CELL.
// Scalars come from a 3-D texture (one texel per grid point), normalised by scalar_map.
//
// Orthographic (the thesis): every cell of one parity projects like the basis hexahedron, whose
// five tetrahedra were classified once per frame on the CPU (core/render/rptint_basis.py); a
// cell has 13 vertices, its 8 corners (thin: scalar_front = scalar_back = s, thickness 0) and
// the thick vertices of its 5 tetrahedra (front point = the cell + the basis offset, scalars
// from the corners with the basis weights, the basis thickness); the index pattern holds the
// basis triangle fans in the basis rendering order.
// PERSPECTIVE: the projection differs from cell to cell, so each tetrahedron's thick vertex is
// found here (the Radon point of the four projected corners, perspective-correct weights, as in
// hapt_dvr.geom) and the order of the five tetrahedra in the cell from the eye's side of their
// shared faces; a cell has 25 vertices, per tetrahedron in drawing order its thick vertex X and
// the four vertices F0..F3 of its fan, which each classify the tetrahedron (the Ternary Truth
// Table, appendix D) to know which corner they are (or X again, where a class has fewer
// triangles); the pattern draws (X, F_i, F_i+1), i = 0..3.
// GRADIENTS: central differences of the grid (one-sided at its border), interpolated like the
// scalars, for the lit iso-surfaces.

uniform sampler3D scalars;
uniform vec2 scalar_map;        // normalised scalar = texel * x + y
uniform ivec3 tex_origin;       // the grid point of texel (0, 0, 0)
uniform ivec3 grid_points;      // nx, ny, nz
uniform ivec3 box_lo;
uniform ivec3 box_size;
uniform ivec3 box_split;
uniform int cells_per_instance;
uniform mat4 grid_to_view;      // index space -> view space
uniform mat4 proj;
#if N_CULL > 0
uniform vec4 cull_plane[N_CULL];  // index space: a cell wholly where dot(xyz, p) + w < 0 is not drawn
#endif

#ifdef PERSPECTIVE
#define VERTS_PER_CELL 25
uniform vec3 eye_index;         // the eye in index space
uniform vec4 w_plane;           // clip w as an affine function of the index-space point
uniform float w_min;            // a cell with a corner at w <= w_min is not drawn
const ivec4 TETS[10] = TET_TEMPLATES;      // per parity: central, then corner tets (tip first)
const vec3 FACE_N[8] = FACE_NORMALS;       // per parity, corner tet 1-4: shared face, to the tip
const float FACE_D[8] = FACE_OFFSETS;
const int TTT[81] = TTT_TABLE;
// the 4 fan vertices F0..F3 of a tetrahedron per class (triangles (X, F_i, F_i+1)): positions in
// the TTT permutation, 4 = X itself (a repeated vertex: an exactly degenerate triangle)
const int FAN[20] = int[20](4, 4, 4, 4,  1, 2, 3, 1,  0, 2, 1, 3,  1, 3, 2, 4,  2, 3, 4, 4);
#elif defined(CELL)
// one triangle (CELL_VERTS 3) or, with edge-on faces, two through grid points (CELL_VERTS 6)
// per cell, its five tetrahedra integrated per fragment (core/render/rptint_cell.py)
#define VERTS_PER_CELL CELL_VERTS
uniform vec4 cell_offset[CELL_VERTS];   // xy: view offset from corner 0; w: the cube corner (6)
uniform vec4 cell_slab_lo[CELL_VERTS];  // xyz: per axis, the depths (minus corner 0's) where the
                                        // vertex's ray enters / leaves the cube's slab (edge-on: -+1e30)
uniform vec4 cell_slab_hi[CELL_VERTS];
uniform vec4 cell_plane_at[2 * CELL_VERTS];  // per parity and vertex: the central faces' planes
uniform vec4 cell_plane_inv_rate[2];    // per parity: 1 / their change per unit depth (capped)
uniform vec4 cell_plane_rate[2];
uniform vec4 cell_weight_lo[2 * CELL_VERTS], cell_weight_hi[2 * CELL_VERTS];  // f_c at the vertex
uniform vec4 cell_rate_lo[2], cell_rate_hi[2];  // d f_c / d depth
uniform mat4 cell_kink_lo[2], cell_kink_hi[2];  // the kinks k_u
uniform vec2 opaque_range;      // a cell whose 8 scalars all lie below x or all above y is fully
                                // transparent (the thesis's discard, per cell): not drawn
#elif defined(SILHOUETTE)
#define VERTS_PER_CELL 15
uniform ivec4 tet_corner[10];   // per parity, the 5 tetrahedra in drawing order: corners 0-7
uniform vec4 sil_offset[30];    // per tetrahedron, its enclosing triangle: view xy - corner 0's
uniform vec4 sil_planes[30];    // ... the 4 face planes' depths there (minus corner 0's depth)
uniform vec4 sil_weight[30];    // ... the corner-scalar weights of the field there, at depth 0
uniform vec4 sil_side[10];      // per tetrahedron: +1 / -1 / 0 front / back-facing / edge-on face
uniform vec4 sil_gradient_z[10];  // ... the corner-scalar weights of d scalar / d depth
#else
#define VERTS_PER_CELL 13
uniform ivec4 tet_corner[10];   // per parity, the 5 tetrahedra in drawing order: corners 0-7
uniform vec4 weight_front[10];  // thick vertex: weights of the tetrahedron's corners at its front
uniform vec4 weight_back[10];   // ... and at its back point
uniform vec4 thick_offset[10];  // xyz: the front point in cell-local index space; w: thickness
#endif

// PERSPECTIVE: every output is written divided by the vertex's w and interpolated linearly in
// screen space (gl_Position has w = 1), the fragment stage dividing by the interpolated 1 / w:
// perspective-correct interpolation done by hand, because llvmpipe's clipper corrupts
// `noperspective` outputs of triangles cut at the image border (NaN or negative 1 / w).
#ifdef PERSPECTIVE
#define VARYING noperspective out
#else
#define VARYING out
#endif
#ifdef CELL
out vec3 f_slab_lo;             // the depths where this pixel's ray enters / leaves the slab of
out vec3 f_slab_hi;             // each axis (relative to corner 0's; edge-on: -1e30 / 1e30)
out vec4 f_planes;              // the central tetrahedron's face planes there
out float f_central;            // the central tetrahedron's field there
flat out vec4 f_kink;
flat out vec4 f_plane_rate;
flat out vec4 f_plane_inv_rate;
flat out float f_rate;          // d f_c / d depth
#elif defined(SILHOUETTE)
out vec4 f_planes;              // the face planes' depths at this pixel, minus corner 0's
out float f_scalar0;            // the scalar where this pixel's ray is at corner 0's depth
flat out vec4 f_side;
flat out float f_gz;            // d scalar / d depth
#else
VARYING vec3 f_segment;         // scalar_front, scalar_back, thickness (PERSPECTIVE: / w)
#endif
#if defined(PERSPECTIVE) || N_CLIP > 0
VARYING vec3 f_front;           // view-space front point (PERSPECTIVE: / w)
#endif
#ifdef PERSPECTIVE
VARYING vec3 f_back;            // scalar_back / w_back, 1 / w_back, 1 / w
#endif
#ifdef GRADIENTS
uniform mat3 gradient_to_view;  // index-space differences -> view-space gradient
VARYING vec3 f_gradient_front;  // (PERSPECTIVE: / w)
VARYING vec3 f_gradient_back;   // (PERSPECTIVE: / w_back)
#endif

float scalar_at(ivec3 p) { return texelFetch(scalars, p - tex_origin, 0).r * scalar_map.x + scalar_map.y; }

ivec3 corner(int c) { return ivec3(c & 1, (c >> 1) & 1, c >> 2); }

vec3 gradient_at(ivec3 p) {
#ifdef GRADIENTS
    vec3 g;
    for (int a = 0; a < 3; ++a) {
        ivec3 lo = p, hi = p;
        lo[a] = max(p[a] - 1, 0);
        hi[a] = min(p[a] + 1, grid_points[a] - 1);
        g[a] = (scalar_at(hi) - scalar_at(lo)) / float(hi[a] - lo[a]);
    }
    return gradient_to_view * g;
#else
    return vec3(0.0);
#endif
}

#if !defined(SILHOUETTE) && !defined(CELL)
void put(vec4 clip, vec3 front, vec3 segment, float w_back, vec3 g_front, vec3 g_back) {
#ifdef PERSPECTIVE
    float q = 1.0 / clip.w;
    gl_Position = vec4(clip.xy * q, 0.0, 1.0);
    f_segment = segment * q;
    f_front = front * q;
    f_back = vec3(segment.y / w_back, 1.0 / w_back, q);
#else
    gl_Position = vec4(clip.xy, 0.0, clip.w);  // z = 0: no near/far clipping, the fragment stage clips
    f_segment = segment;
#if N_CLIP > 0
    f_front = front;
#endif
    float q = 1.0;
    w_back = 1.0;
#endif
#ifdef GRADIENTS
    f_gradient_front = g_front * q;
    f_gradient_back = g_back / w_back;
#endif
}

void thin(ivec3 p) {
    float s = scalar_at(p);
    vec4 v = grid_to_view * vec4(vec3(p), 1.0);
    vec4 clip = proj * v;
    vec3 g = gradient_at(p);
    put(clip, v.xyz, vec3(s, s, 0.0), clip.w, g, g);
}

#endif

void main() {
    int local = gl_VertexID / VERTS_PER_CELL;
    int role = gl_VertexID - local * VERTS_PER_CELL;
    int n = gl_InstanceID * cells_per_instance + local;
    gl_Position = vec4(2.0, 2.0, 0.0, 1.0);  // outside the view: a cell not drawn
#if !defined(SILHOUETTE) && !defined(CELL)
    f_segment = vec3(0.0);
#endif
    if (n >= box_size.x * box_size.y * box_size.z) return;
    ivec3 a = ivec3(n % box_size.x, (n / box_size.x) % box_size.y, n / (box_size.x * box_size.y));
    ivec3 cell;
    for (int k = 0; k < 3; ++k)
        cell[k] = box_lo[k] + (a[k] < box_split[k] ? a[k] : box_size[k] - 1 - (a[k] - box_split[k]));
    vec3 c = vec3(cell);
#if N_CULL > 0
    for (int k = 0; k < N_CULL; ++k)  // the cell's farthest corner along the plane's normal
        if (dot(cull_plane[k].xyz, c) + cull_plane[k].w + dot(max(cull_plane[k].xyz, vec3(0.0)), vec3(1.0)) < 0.0)
            return;
#endif
    int parity = (cell.x + cell.y + cell.z) & 1;
#ifdef PERSPECTIVE
    if (dot(w_plane.xyz, c) + w_plane.w + dot(min(w_plane.xyz, vec3(0.0)), vec3(1.0)) <= w_min) return;
    // the five tetrahedra in drawing order: corner tets behind the central one, central, others
    int slot = role / 5, r = role - 5 * (role / 5);
    bool behind[4];
    int n_behind = 0;
    for (int u = 0; u < 4; ++u) {
        behind[u] = dot(FACE_N[4 * parity + u], eye_index - c) - FACE_D[4 * parity + u] < 0.0;
        n_behind += int(behind[u]);
    }
    int tet = 0, kb = 0, kf = 0;
    for (int u = 0; u < 4; ++u) {
        if (behind[u]) { if (kb == slot) tet = u + 1; ++kb; }
        else { if (n_behind + 1 + kf == slot) tet = u + 1; ++kf; }
    }
    ivec4 q = TETS[5 * parity + tet];
    ivec3 p[4];
    vec3 v[4];
    vec4 cl[4];
    vec2 xy[4];
    for (int i = 0; i < 4; ++i) {
        p[i] = cell + corner(q[i]);
        v[i] = (grid_to_view * vec4(vec3(p[i]), 1.0)).xyz;
        cl[i] = proj * vec4(v[i], 1.0);
        xy[i] = cl[i].xy / cl[i].w;
    }
    vec2 e1 = xy[1] - xy[0], e2 = xy[2] - xy[0], e3 = xy[3] - xy[0], e4 = xy[1] - xy[2], e5 = xy[1] - xy[3];
    float c1 = e1.x * e2.y - e1.y * e2.x, c2 = e1.x * e3.y - e1.y * e3.x;
    float c3 = e2.x * e3.y - e2.y * e3.x, c4 = e4.x * e5.y - e4.y * e5.x;
    int who = 4;  // the thick vertex, or (r < 4) the r-th vertex of the fan from the Ternary Truth Table
    if (r < 4) {
        int code = TTT[27 * (int(sign(c1)) + 1) + 9 * (int(sign(c2)) + 1) + 3 * (int(sign(c3)) + 1)
                       + (int(sign(c4)) + 1)];
        int f = FAN[4 * (code & 15) + r];
        who = f < 4 ? (code >> (4 + 2 * f)) & 3 : 4;
    }
    if (who < 4) {
        thin(p[who]);
        return;
    }
    // the affine dependency of the projected corners (signed minors): its two sides' simplices
    // project onto the thick vertex X (core/render/classification.py)
    float lam[4] = float[4](c4, -c3, c2, -c1);
    vec3 pa = vec3(0.0), pb = vec3(0.0), ga = vec3(0.0), gb = vec3(0.0);
    float sa = 0.0, sb = 0.0, wa = 0.0, wb = 0.0;
    int na = 0, nb = 0, ia = 0, ib = 0;
    for (int i = 0; i < 4; ++i) {
        float s = scalar_at(p[i]);
        vec3 g = gradient_at(p[i]);
        float wpos = max(lam[i], 0.0) / cl[i].w, wneg = max(-lam[i], 0.0) / cl[i].w;
        pa += wpos * v[i]; sa += wpos * s; ga += wpos * g; wa += wpos;
        pb += wneg * v[i]; sb += wneg * s; gb += wneg * g; wb += wneg;
        if (lam[i] > 0.0) { ++na; ia = i; }
        if (lam[i] < 0.0) { ++nb; ib = i; }
    }
    if (na == 0 || nb == 0) { thin(p[0]); return; }  // a flat projection: every triangle degenerate
    pa /= wa; sa /= wa; ga /= wa; pb /= wb; sb /= wb; gb /= wb;
    if (na == 1) { pa = v[ia]; }  // X exactly on the lone vertex
    if (nb == 1) { pb = v[ib]; }
    bool a_front = pa.z >= pb.z;
    vec3 front = a_front ? pa : pb, back = a_front ? pb : pa;
    vec4 clip = proj * vec4(front, 1.0);
    float w_back = (proj * vec4(back, 1.0)).w;
    put(clip, front, vec3(a_front ? sa : sb, a_front ? sb : sa, distance(pa, pb)), w_back,
        a_front ? ga : gb, a_front ? gb : ga);
#elif defined(CELL)
    int u = CELL_VERTS * parity + role;
    vec4 slo = vec4(scalar_at(cell), scalar_at(cell + ivec3(1, 0, 0)), scalar_at(cell + ivec3(0, 1, 0)),
                    scalar_at(cell + ivec3(1, 1, 0)));
    vec4 shi = vec4(scalar_at(cell + ivec3(0, 0, 1)), scalar_at(cell + ivec3(1, 0, 1)),
                    scalar_at(cell + ivec3(0, 1, 1)), scalar_at(cell + ivec3(1, 1, 1)));
    vec4 lo8 = min(slo, shi), hi8 = max(slo, shi);
    if (max(max(hi8.x, hi8.y), max(hi8.z, hi8.w)) < opaque_range.x
        || min(min(lo8.x, lo8.y), min(lo8.z, lo8.w)) > opaque_range.y) return;  // every vertex at one point
    vec4 v0 = grid_to_view * vec4(c, 1.0);
#if CELL_VERTS == 6
    vec4 v = grid_to_view * vec4(vec3(cell + corner(int(cell_offset[role].w))), 1.0);  // shared bit for bit
#else
    vec4 v = v0 + vec4(cell_offset[role].xy, 0.0, 0.0);
#endif
    vec4 clip = proj * v;
    gl_Position = vec4(clip.xy, 0.0, clip.w);
    f_slab_lo = cell_slab_lo[role].xyz;
    f_slab_hi = cell_slab_hi[role].xyz;
    f_planes = cell_plane_at[u];
    f_central = dot(cell_weight_lo[u], slo) + dot(cell_weight_hi[u], shi);
    f_kink = cell_kink_lo[parity] * slo + cell_kink_hi[parity] * shi;
    f_plane_rate = cell_plane_rate[parity];
    f_plane_inv_rate = cell_plane_inv_rate[parity];
    f_rate = dot(cell_rate_lo[parity], slo) + dot(cell_rate_hi[parity], shi);
#if N_CLIP > 0
    f_front = vec3(v.xy, v0.z);
#endif
#elif defined(SILHOUETTE)
    // one triangle per tetrahedron: vertex role % 3 of the role / 3-th in drawing order
    int tet = role / 3, t = 5 * parity + tet, u = 3 * t + role - 3 * tet;
    ivec4 q = tet_corner[t];
    vec4 s4 = vec4(scalar_at(cell + corner(q.x)), scalar_at(cell + corner(q.y)),
                   scalar_at(cell + corner(q.z)), scalar_at(cell + corner(q.w)));
    vec4 v = grid_to_view * vec4(c, 1.0) + vec4(sil_offset[u].xy, 0.0, 0.0);
    vec4 clip = proj * v;
    gl_Position = vec4(clip.xy, 0.0, clip.w);
    f_planes = sil_planes[u];
    f_scalar0 = dot(sil_weight[u], s4);
    f_side = sil_side[t];
    f_gz = dot(sil_gradient_z[t], s4);
#if N_CLIP > 0
    f_front = v.xyz;
#endif
#else
    if (role < 8) {
        thin(cell + corner(role));
        return;
    }
    int t = 5 * parity + role - 8;
    ivec4 q = tet_corner[t];
    ivec3 p0 = cell + corner(q.x), p1 = cell + corner(q.y), p2 = cell + corner(q.z), p3 = cell + corner(q.w);
    vec4 s4 = vec4(scalar_at(p0), scalar_at(p1), scalar_at(p2), scalar_at(p3));
    vec4 v = grid_to_view * vec4(c + thick_offset[t].xyz, 1.0);
    vec4 clip = proj * v;
    vec3 segment = vec3(dot(weight_front[t], s4), dot(weight_back[t], s4), thick_offset[t].w);
#ifdef GRADIENTS
    mat4x3 g = mat4x3(gradient_at(p0), gradient_at(p1), gradient_at(p2), gradient_at(p3));
    put(clip, v.xyz, segment, clip.w, g * weight_front[t], g * weight_back[t]);
#else
    put(clip, v.xyz, segment, clip.w, vec3(0.0), vec3(0.0));
#endif
#endif
}
