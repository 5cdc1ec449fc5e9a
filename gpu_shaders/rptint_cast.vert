#version 410
// RPTINT brick casting, vertex stage (core/render/rptint_cast.py): one instance per unit, a box
// of at most UNIT_CELLS^3 cells of a drawn box (a run of visible bricks), the instance's unit
// being the gl_InstanceID-th in the box's traversal order (per axis unit_split units ascending
// from the box's low end, the rest descending from its top: the cells' rule of
// core/render/rptint_order.py, one level up). The unit is drawn as its EXIT faces -- the faces
// a ray through it leaves by, which tile its projection once -- 6 faces x 2 triangles, the
// others collapsed to a point outside the view; the fragment stage casts the ray through the
// unit's cells (rptint_cast.frag). Nothing per cell is stored or computed here.

uniform ivec3 box_lo;
uniform ivec3 box_hi;
uniform ivec3 unit_origin;   // units start at unit_origin + UNIT_CELLS * m (clipped to the box)
uniform ivec3 unit_count;
uniform ivec3 unit_split;
uniform mat4 grid_to_view;   // index space -> view space
uniform mat4 proj;
#ifdef PERSPECTIVE
uniform vec3 eye_index;      // the eye in index space
#else
uniform ivec3 exit_side;     // per axis: +1 rays leave by the high face, -1 the low one, 0 edge-on
#endif

flat out ivec3 f_lo;         // the unit's cells f_lo <= c < f_hi
flat out ivec3 f_hi;

const int QUAD_U[6] = int[6](0, 1, 1, 0, 1, 0);
const int QUAD_V[6] = int[6](0, 0, 1, 0, 1, 1);

void main() {
    gl_Position = vec4(2.0, 2.0, 0.0, 1.0);  // outside the view: a face not drawn
    int n = gl_InstanceID;
    ivec3 a = ivec3(n % unit_count.x, (n / unit_count.x) % unit_count.y, n / (unit_count.x * unit_count.y));
    ivec3 lo, hi;
    for (int k = 0; k < 3; ++k) {
        int m = a[k] < unit_split[k] ? a[k] : unit_count[k] - 1 - (a[k] - unit_split[k]);
        lo[k] = max(unit_origin[k] + UNIT_CELLS * m, box_lo[k]);
        hi[k] = min(unit_origin[k] + UNIT_CELLS * (m + 1), box_hi[k]);
    }
    f_lo = lo;
    f_hi = hi;
    int face = gl_VertexID / 6, corner = gl_VertexID - 6 * face;
    int axis = face >> 1, high = face & 1;
#ifdef PERSPECTIVE
    bool leaves = high == 1 ? eye_index[axis] < float(hi[axis]) : eye_index[axis] > float(lo[axis]);
#else
    bool leaves = exit_side[axis] == (high == 1 ? 1 : -1);
#endif
    if (!leaves) return;
    int b = axis == 0 ? 1 : 0, c = axis == 2 ? 1 : 2;
    ivec3 p;
    p[axis] = high == 1 ? hi[axis] : lo[axis];
    p[b] = QUAD_U[corner] == 1 ? hi[b] : lo[b];
    p[c] = QUAD_V[corner] == 1 ? hi[c] : lo[c];
    vec4 clip = proj * (grid_to_view * vec4(vec3(p), 1.0));
    gl_Position = vec4(clip.xy, 0.0, clip.w);  // z = 0: no near/far clipping, the fragment stage clips
}
