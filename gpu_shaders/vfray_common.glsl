// VF-Ray-GPU (thesis 3.1, appendix B): what the kernels share -- the data structures of thesis
// Fig. 3.3 as shader storage buffers, the per-frame ray set-up, the exact orientation predicates
// that decide which face a ray crosses, face creation (z and scalar plane equations), the
// computedFaces hash, the cell walk through conTet and the segment integration by partial
// pre-integration (Moreland & Angel; thesis 2.1.1), the same psi table as HAPT.
//
// Conventions (core/render/vfray.py):
// * A tetrahedron's vertices come from tetList in the thesis's order; face fi is
//   (v_i, v_{i+1}, v_{i+2}) (indices mod 4), the vertex v_{i+3} is opposite it, and
//   conTet[t][fi] is the tetrahedron across it (t itself on the boundary).
// * The walk runs in view space (the eye looks down -z). A ray is (u, v): orthographic
//   rays start at (u, v, 0) and run along (0, 0, -1); perspective rays start at the eye
//   (the origin) and run along (u, v, -1). Either way the ray parameter t is the depth -z,
//   the near plane is t = t_near (the far plane cuts nothing, as in every renderer of the
//   house: Camera.near_plane; t_far is a sentinel past any depth), and a segment's length is
//   (t_b - t_f) * |direction|.
// * orient(x, y) says on which side of the plane through the ray and the edge x -> y the
//   ray passes (orthographic: the sign of the 2-D cross product of x - P and y - P; perspective:
//   the sign of d . (x cross y)). A ray crosses the triangle (x, y, z) iff the three orient
//   values agree. Ties (the ray through an edge or a vertex) are broken by Simulation of
//   Simplicity: the ray is moved by (eps, eps^2) in the image plane, the signs of the
//   eps and eps^2 terms decide, then the vertex indices. The value of orient(x, y) depends on
//   the two vertices and the ray only (computed in a canonical vertex order, `precise`), so
//   every tetrahedron around an edge takes the same decision: the walk is topologically
//   consistent and a ray through vertices and edges is neither lost nor counted twice.

#ifndef HASH_SIZE
#define HASH_SIZE 32
#endif

struct VisFace {
    vec4 z_plane;  // xyz: the face's depth equation (see eval_face); w: the face id (int bits)
    vec4 s_plane;  // xyz: the face's scalar equation; w: unused
};

layout(std430, binding = 0) readonly buffer Positions { float positions[]; };  // world xyz
layout(std430, binding = 1) readonly buffer Scalars { float scalars[]; };      // normalised s
layout(std430, binding = 2) buffer ViewVertices { vec4 view_vertices[]; };     // view xyz, s
layout(std430, binding = 3) readonly buffer TetList { int tet_list[]; };       // 4 per tet
// 4 per tet: the neighbour across face fi (bits 0-25; the tet itself on the boundary) and in
// bits 26 + 2 k the neighbour's slot for the vertex at position k of face fi (slot (fi + k) % 4)
layout(std430, binding = 4) readonly buffer ConTet { uint con_tet[]; };
layout(std430, binding = 5) readonly buffer ExtFaces { int ext_faces[]; };     // tet * 4 + fi
layout(std430, binding = 6) buffer VisFaces { VisFace vis_faces[]; };
layout(std430, binding = 7) buffer WorkItems { ivec4 work_items[]; };          // projVisFaces tiles
layout(std430, binding = 8) buffer Counters { uint counters[]; };
// the ray list, two ivec4 per ray: (tet | slots of the entry face's a, b, c << 26, the ids of
// a, b, c) and (t, s at the entry as float bits, pixel, the pixel's next ray or -1); tet -1: a
// finished run (the eye's own cell)
layout(std430, binding = 9) buffer Rays { ivec4 rays[]; };
layout(std430, binding = 10) buffer RayColour { vec4 ray_rgba[]; };  // each ray's premultiplied run
layout(std430, binding = 11) buffer Heads { int heads[]; };          // each pixel's last ray, or -1
layout(std430, binding = 12) buffer Image { vec4 image[]; };  // heads and image: the band's rows
// the transfer function (tf_size vec4: colour, attenuation) then its kinks as int bits
// (vfray_mesh.transfer_kinks: the next kink after entry i, then the previous one before it)
layout(std430, binding = 13) readonly buffer Tables { vec4 tables[]; };

// counters[]
#define C_VISIBLE 0
#define C_WORK 1          // work items (tiles) the second kernel made
#define C_RAYS 4          // rays in the list
#define C_CELLS_LO 5
#define C_CELLS_HI 6
#define C_LOST 7
#define C_TERMINATED 8
#define C_EYE 9           // rays from the eye
#define C_CAST 10         // 10, 11, 12: the indirect dispatch of the ray-casting kernel
#define C_TILES 13        // 13, 14, 15: the indirect dispatch of the visible-set kernel
#define C_BOX 16          // 16-19: the box (col0, row0, col1, row1) of the pixels with rays
#define C_RESOLVE 20      // 20, 21, 22: the indirect dispatch of the resolve (over the box)

uniform ivec2 image_size;
uniform int band_row0;      // the rows of the image in this pass: heads[] and image[] hold them
uniform int band_rows;
uniform vec3 pixel_to_u;    // u = dot(vec3(col + .5, row + .5, 1), pixel_to_u)
uniform vec3 pixel_to_v;
uniform float t_near;
uniform float t_far;
uniform float hash_z_min;   // computedFaces: slot = (z_centroid - hash_z_min) * hash_z_scale
uniform float hash_z_scale;
uniform float max_opacity;  // early ray termination (1: off)
uniform uint max_steps;
uniform uint work_capacity;
uniform uint ray_capacity;
uniform sampler2D tf_texture;
uniform float tf_size;
uniform sampler2D psi_texture;
uniform float psi_size;
uniform vec2 inv_size;      // 1 / image width, 1 / tf_size

// Grids wider than 65535 workgroups (the least a GL implementation must allow in x) run as
// x by y: the linear workgroup and invocation indices
uint group_index() { return gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x; }
uint global_index() { return group_index() * gl_WorkGroupSize.x + gl_LocalInvocationID.x; }

ivec4 tet_vertices(int t) {
    return ivec4(tet_list[4 * t], tet_list[4 * t + 1], tet_list[4 * t + 2], tet_list[4 * t + 3]);
}

// ------------------------------------------------------------------ rays
struct Pixel {
    vec2 uv;        // the ray's image-plane coordinates
    float dir_len;  // |direction|: length per unit of t
    int index;      // row * width + col
};

Pixel make_pixel(int index) {
    Pixel p;
    // row and column without integer division (no vector instruction for it on a CPU)
    float row = floor((float(index) + 0.5) * inv_size.x);
    vec3 c = vec3(float(index) - row * float(image_size.x) + 0.5, row + 0.5, 1.0);
    p.uv = vec2(dot(c, pixel_to_u), dot(c, pixel_to_v));
#ifdef PERSPECTIVE
    p.dir_len = length(vec3(p.uv, 1.0));
#else
    p.dir_len = 1.0;
#endif
    p.index = index;
    return p;
}

// On which side of the edge x -> y the ray passes. The value depends on the edge and the ray
// only and is exactly antisymmetric: orient(y, x) = !orient(x, y) -- the products commute and
// `precise` forbids fusing them, so swapping x and y negates every term exactly. Ties are broken
// by Simulation of Simplicity (the ray moved by (eps, eps^2)), then by the vertex indices.
// Written without branches: a software rasteriser runs both sides of every branch. ``area``: the
// value whose sign decides (twice the signed area of the triangle (P, x, y) in the image plane;
// perspective: the triple product d . (x cross y)), so ``area(y, x) = -area(x, y)`` exactly.
bool orient_area(vec3 x, vec3 y, int ix, int iy, vec2 uv, out float area) {
#ifdef PERSPECTIVE
    precise vec3 m = cross(x, y);
    precise float e = uv.x * m.x + uv.y * m.y - m.z;  // d . (x cross y), d = (u, v, -1)
    float tie = m.x != 0.0 ? m.x : m.y;              // the eps, eps^2 terms of d = (u + eps, v + eps^2, -1)
#else
    precise float ax = x.x - uv.x, ay = x.y - uv.y, bx = y.x - uv.x, by = y.y - uv.y;
    precise float e = ax * by - ay * bx;             // cross(x - P, y - P)
    float tie = x.y != y.y ? x.y - y.y : y.x - x.x;  // the eps, eps^2 terms of P = (u + eps, v + eps^2)
#endif
    area = e;
    // last: the edge runs along the ray; any antisymmetric rule
    return e != 0.0 ? e > 0.0 : (tie != 0.0 ? tie > 0.0 : ix < iy);
}

bool orient(vec3 x, vec3 y, int ix, int iy, vec2 uv) {
    float area;
    return orient_area(x, y, ix, iy, uv, area);
}

// ------------------------------------------------------------------ face creation
// The thesis's face parameters: the depth t and the scalar s over the face as plane equations
// in the image-plane coordinates (u, v) of the ray. Orthographic: t = z_plane . (u, v, 1) and
// s = s_plane . (u, v, 1). Perspective: 1/t = z_plane . (u, v, 1) and s/t = s_plane . (u, v, 1)
// (both affine in (u, v) over a plane seen from the eye).
void create_face(vec4 x, vec4 y, vec4 z, out vec3 z_plane, out vec3 s_plane) {
    vec3 e1 = y.xyz - x.xyz, e2 = z.xyz - x.xyz;
    vec3 n = cross(e1, e2);
    float ds1 = y.w - x.w, ds2 = z.w - x.w;
#ifdef PERSPECTIVE
    float k = dot(n, x.xyz);                 // plane n . p = k
    float ik = 1.0 / k;
    z_plane = vec3(n.x, n.y, -n.z) * ik;      // 1/t = (n . (u, v, -1)) / k
    vec3 g = (ds1 * cross(e2, n) + ds2 * cross(n, e1)) / dot(n, n);  // in-plane gradient of s
    float s0 = x.w - dot(g, x.xyz);           // s(p) = s0 + g . p
    s_plane = s0 * z_plane + vec3(g.x, g.y, -g.z);
#else
    float inz = 1.0 / n.z;
    z_plane = vec3(n.x * inz, n.y * inz, 0.0);    // t = -z on the plane
    z_plane.z = -x.z - z_plane.x * x.x - z_plane.y * x.y;
    vec2 gs = vec2(ds1 * e2.y - ds2 * e1.y, ds2 * e1.x - ds1 * e2.x) * inz;
    s_plane = vec3(gs, x.w - gs.x * x.x - gs.y * x.y);
#endif
}

float clamp_finite(float value, float lo, float hi) {  // NaN -> lo
    return value >= lo ? (value <= hi ? value : hi) : lo;
}

// t and s where the ray crosses the face, kept inside the face's own depth and scalar ranges
// (the crossing is a convex combination of its vertices: this bounds rounding on faces seen
// almost edge-on)
vec2 eval_face(vec3 z_plane, vec3 s_plane, vec4 x, vec4 y, vec4 z, vec2 uv) {
    vec3 w = vec3(uv, 1.0);
#ifdef PERSPECTIVE
    float t = 1.0 / dot(z_plane, w);
    float s = t * dot(s_plane, w);
#else
    float t = dot(z_plane, w);
    float s = dot(s_plane, w);
#endif
    float z_lo = min(min(x.z, y.z), z.z), z_hi = max(max(x.z, y.z), z.z);
    float s_lo = min(min(x.w, y.w), z.w), s_hi = max(max(x.w, y.w), z.w);
    return vec2(clamp_finite(t, -z_hi, -z_lo), clamp_finite(s, s_lo, s_hi));
}

// ------------------------------------------------------------------ integration
vec4 transfer_at(float x) {  // x = s (N - 1): the table's linear filter (entry k exactly at k)
    return textureLod(tf_texture, vec2((x + 0.5) * inv_size.y, 0.5), 0.0);
}

// the same from the table buffer: a gather, nearly free where few lanes need it
vec4 transfer_read(float x) {
    int i = min(int(x), int(tf_size) - 2);
    return mix(tables[i], tables[i + 1], x - float(i));
}

int kink_read(int k) {  // k < N: the next breakpoint after entry k; N + k: the previous before it
    return floatBitsToInt(tables[int(tf_size) + (k >> 2)][k & 3]);
}

// the breakpoints around table coordinate x: (the largest <= x or -1, the smallest >= x or N)
ivec2 bracket(float x) {
    int n = int(tf_size);
    return ivec2(kink_read(n + min(int(floor(x)) + 1, n - 1)), kink_read(max(int(ceil(x)) - 1, 0)));
}

// one piece whose colour and attenuation are linear in t: partial pre-integration
vec4 piece(vec4 F, vec4 B, float l) {
    float tf_ = F.a * l, tb_ = B.a * l;
    float zeta = exp(-0.5 * (tf_ + tb_));
    vec2 gamma = vec2(tf_, tb_) / (1.0 + vec2(tf_, tb_));
    float psi = textureLod(psi_texture, gamma + 0.5 / psi_size, 0.0).r;
    return vec4(B.rgb * (psi - zeta) + F.rgb * (1.0 - psi), 1.0 - zeta);
}

void composite(inout vec4 acc, vec4 c) { acc += (1.0 - acc.a) * c; }

// ------------------------------------------------------------------ the cell walk
// State of one ray between two cells: the current tetrahedron and the face it entered through,
// (a, b, c) ordered so that orient(a, b) = orient(b, c) = orient(c, a) = true, with their vertex
// ids, view positions and slots in the tetrahedron (so a step reads only the fourth vertex and
// one conTet entry); at the entry point the depth t, the scalar as a table coordinate
// x = s (N - 1), the transfer function there (front) and the breakpoints around x.
struct Walk {
    int tet;
    ivec3 slots;
    ivec3 ids;
    vec4 a, b, c;   // view xyz, s
    vec3 area;      // orient_area of the edges (a, b), (b, c), (c, a): all >= 0
    float t, x;
    vec4 front;
    ivec2 kinks;
    vec4 acc;       // premultiplied RGBA, front to back
    uint steps;
};

// Integrate from the walk's point (w.x, transfer function w.front) to table coordinate xb over
// the length l, split at the transfer function's breakpoints in the direction of travel so that
// every piece has a linear transfer function (partial pre-integration is exact there); front to
// back into w.acc. One loop, one piece for a segment that crosses no breakpoint (nearly all):
// the breakpoints around x travel with the walk, so the common case reads no table.
void integrate(inout Walk w, float xb, float l) {
    float xf = w.x;
    bool rising = xb > xf;
    float inv = xb != xf ? 1.0 / (xb - xf) : 0.0;
    float done = 0.0;  // fraction of the segment already integrated
    while (true) {
        int k = rising ? w.kinks.y : w.kinks.x;
        bool split = rising ? float(k) < xb : float(k) > xb;
        float x = split ? float(k) : xb;
        float f = split ? (x - xf) * inv : 1.0;
        vec4 at = transfer_at(x);
        composite(w.acc, piece(w.front, at, (f - done) * l));
        w.front = at;
        if (!split) break;
        done = f;
        // one read of the next breakpoint in the direction of travel (a masked gather: only
        // the lanes that split load it; docs/benchmarks.md, VF-Ray: 12% less CPU on SPX)
        int next = kink_read(rising ? k : int(tf_size) + k);
        w.kinks = rising ? ivec2(k, next) : ivec2(next, k);
    }
    w.x = xb;
}

const int NEIGHBOUR_MASK = (1 << 26) - 1;

// computedFaces (thesis 3.1, Fig. 3.4): a small per-invocation hash of the faces created by this
// invocation's earlier rays, indexed by the z of the face's centroid (the first slot at the
// volume's minimum z, the last at its maximum) and tagged with (tet, face) against collisions
#if HASH_SIZE > 0
int cf_key[HASH_SIZE];
vec3 cf_z_plane[HASH_SIZE];
vec3 cf_s_plane[HASH_SIZE];
#endif

void clear_cache() {
#if HASH_SIZE > 0
    for (int i = 0; i < HASH_SIZE; ++i) cf_key[i] = -1;
#endif
}

// the slots in the neighbour across `face` of the vertices at slots `slots` (on that face)
ivec3 neighbour_slots(uint cross_, ivec3 slots, int face) {
    uvec3 shift = 26u + 2u * uvec3((slots - face) & 3);
    return ivec3((uvec3(cross_) >> shift) & 3u);
}

// the walk's table coordinate, transfer function and breakpoints at table coordinate x
void set_scalar(inout Walk w, float x) {
    w.x = x;
    w.front = transfer_read(x);
    w.kinks = bracket(x);
}

// the ray's start: tetrahedron, the entry face's vertex slots in it (a, b, c), depth, scalar
void start_walk(out Walk w, int tet, ivec3 slots, ivec3 ids, float t, float s, vec2 uv) {
    w.tet = tet;
    w.slots = slots;
    w.ids = ids;
    w.a = view_vertices[ids.x];
    w.b = view_vertices[ids.y];
    w.c = view_vertices[ids.z];
    orient_area(w.a.xyz, w.b.xyz, ids.x, ids.y, uv, w.area.x);
    orient_area(w.b.xyz, w.c.xyz, ids.y, ids.z, uv, w.area.y);
    orient_area(w.c.xyz, w.a.xyz, ids.z, ids.x, uv, w.area.z);
    w.t = t;
    set_scalar(w, clamp(s, 0.0, 1.0) * (tf_size - 1.0));
    w.acc = vec4(0.0);
    w.steps = 0u;
}

// Where the ray leaves the walk's tetrahedron: the exit face from two orientation tests against
// the fourth vertex d -- the exit is (a, b, d), (b, c, d) or (c, a, d), the one whose edges to
// d enclose the ray -- and the depth and scalar there from the face created or read from
// computedFaces.
struct Exit {
    vec4 x, y, d;  // the exit face (x, y, d), in the walk's winding
    ivec3 ids, slots;
    vec3 area;     // orient_area of its edges (x, y), (y, d), (d, x)
    int face;      // its index in the tetrahedron (thesis order)
    float t, xs;   // depth and table coordinate where the ray crosses it
};

Exit find_exit(Walk w, Pixel px) {
    Exit e;
    int sd = 6 - w.slots.x - w.slots.y - w.slots.z;
    int id_d = tet_list[4 * w.tet + sd];
    e.d = view_vertices[id_d];
    float e_da, e_db, e_dc;
    bool ga = orient_area(e.d.xyz, w.a.xyz, id_d, w.ids.x, px.uv, e_da);
#if HASH_SIZE > 0
    bool g2 = orient(e.d.xyz, ga ? w.b.xyz : w.c.xyz, id_d, ga ? w.ids.y : w.ids.z, px.uv);
#else
    bool gb = orient_area(e.d.xyz, w.b.xyz, id_d, w.ids.y, px.uv, e_db);
    bool gc = orient_area(e.d.xyz, w.c.xyz, id_d, w.ids.z, px.uv, e_dc);
    bool g2 = ga ? gb : gc;
#endif
    bool abd = ga && !g2, cad = !ga && g2;  // otherwise (b, c, d)
    int out_slot = abd ? w.slots.z : (cad ? w.slots.y : w.slots.x);  // the vertex left behind
    e.x = abd ? w.a : (cad ? w.c : w.b);
    e.y = abd ? w.b : (cad ? w.a : w.c);
    e.ids = ivec3(abd ? w.ids.xy : (cad ? w.ids.zx : w.ids.yz), id_d);
    e.slots = ivec3(abd ? w.slots.xy : (cad ? w.slots.zx : w.slots.yz), sd);
    e.face = (out_slot + 1) & 3;  // thesis order: face fi is opposite vertex v_(i+3)
#if HASH_SIZE > 0
    vec3 zp, spl;
    int key = w.tet * 4 + e.face;
    float zc = (e.x.z + e.y.z + e.d.z) * (1.0 / 3.0);
    int slot = clamp(int((zc - hash_z_min) * hash_z_scale), 0, HASH_SIZE - 1);
    if (cf_key[slot] == key) {
        zp = cf_z_plane[slot];
        spl = cf_s_plane[slot];
    } else {
        create_face(e.x, e.y, e.d, zp, spl);
        cf_key[slot] = key;
        cf_z_plane[slot] = zp;
        cf_s_plane[slot] = spl;
    }
    vec2 ts = eval_face(zp, spl, e.x, e.y, e.d, px.uv);
    e.area = vec3(0.0);  // not used with the hash
#else
    // Without the hash (CPU rasterisers) the crossing comes from the orientation tests
    // themselves: the areas of the exit face's three edges (the two to d computed here, the
    // third carried from the entry face) are the barycentric coordinates of the ray's crossing
    // (a vertex weighs the area of the edge opposite it; perspective: the triple products), so
    // the depth and the scalar there are their convex combination -- the point of the face's
    // plane equations, without creating them (docs/benchmarks.md, VF-Ray: 11-13% less CPU)
    e.area = abd ? vec3(w.area.x, -e_db, e_da) : (cad ? vec3(w.area.z, -e_da, e_dc)
                                                      : vec3(w.area.y, -e_dc, e_db));
    float sum = e.area.x + e.area.y + e.area.z;
    vec3 lam = sum > 0.0 ? e.area.yzx * (1.0 / sum) : vec3(1.0 / 3.0);  // weights of x, y, d
    vec2 ts = vec2(-(lam.x * e.x.z + lam.y * e.y.z + lam.z * e.d.z),
                   lam.x * e.x.w + lam.y * e.y.w + lam.z * e.d.w);
#endif
    e.t = max(ts.x, w.t);
    e.xs = clamp(ts.y, 0.0, 1.0) * (tf_size - 1.0);
    return e;
}

// into the neighbour across the exit face; false on the boundary
bool cross_face(inout Walk w, Exit e) {
    uint entry = con_tet[4 * w.tet + e.face];
    int next = int(entry & uint(NEIGHBOUR_MASK));
    bool inside = next != w.tet;
    w.slots = neighbour_slots(entry, e.slots, e.face);
    w.tet = next;
    w.ids = e.ids;
    w.a = e.x;
    w.b = e.y;
    w.c = e.d;
    w.area = e.area;
    w.t = e.t;
    return inside;
}

// One cell: its exit, the segment integrated, the step to the neighbour. Returns false when the
// ray leaves the mesh or is opaque enough (the far plane cuts nothing: Camera.near_plane).
bool walk_step(inout Walk w, Pixel px) {
    Exit e = find_exit(w, px);
#ifdef WALK_FLOOR  // bench probe: the walk alone (bench/vfray_vs_vtk.py)
    w.acc += vec4(1e-6 * (e.t - w.t) * (e.xs + w.x));
    w.x = e.xs;
#else
    integrate(w, e.xs, (e.t - w.t) * px.dir_len);
#endif
    w.steps += 1u;
    return cross_face(w, e) && w.acc.a < max_opacity;
}

// A ray that enters the mesh before the near plane (the plane cuts the mesh: NEAR_CLIP, compiled
// in only then) walks to it without integrating and starts there, in the cell that holds the
// near point. False when it leaves the mesh before.
bool walk_to_near(inout Walk w, Pixel px) {
    while (w.t < t_near) {
        Exit e = find_exit(w, px);
        if (e.t >= t_near) {
            set_scalar(w, mix(w.x, e.xs, (t_near - w.t) / (e.t - w.t)));
            w.t = t_near;
            return true;
        }
        w.x = e.xs;
        w.steps += 1u;
        if (!cross_face(w, e)) return false;
    }
    return true;
}

void add_cells(uint n) {
    uint before = atomicAdd(counters[C_CELLS_LO], n);
    if (before + n < before) atomicAdd(counters[C_CELLS_HI], 1u);
}

// a ray's start in the list (and its pixel's list of runs); the index is below ray_capacity
void write_ray(uint index, int tet, ivec3 slots, ivec3 ids, float t, float s, int pixel) {
    int previous = atomicExchange(heads[pixel - band_row0 * image_size.x], int(index));
    int tet_slots = tet < 0 ? -1 : tet | (slots.x << 26) | (slots.y << 28) | (slots.z << 30);
    rays[2u * index] = ivec4(tet_slots, ids);
    rays[2u * index + 1u] = ivec4(floatBitsToInt(t), floatBitsToInt(s), pixel, previous);
}

// a new ray joins the list; -1 when the list is full (the host sees the count, grows the list
// and renders again)
int push_ray(int tet, ivec3 slots, ivec3 ids, float t, float s, int pixel) {
    uint index = atomicAdd(counters[C_RAYS], 1u);
    if (index >= ray_capacity) return -1;
    write_ray(index, tet, slots, ids, t, s, pixel);
    return int(index);
}

// the ray at this index of the list: false for a finished run
bool read_ray(uint index, out Walk w, out Pixel px) {
    ivec4 head = rays[2u * index], tail = rays[2u * index + 1u];
    bool walk = head.x != -1;
    ivec3 slots = ivec3(head.x >> 26, head.x >> 28, head.x >> 30) & 3;
    px = make_pixel(tail.z);
    start_walk(w, walk ? head.x & NEIGHBOUR_MASK : 0, slots, head.yzw, intBitsToFloat(tail.x),
               intBitsToFloat(tail.y), px.uv);
    return walk;
}
