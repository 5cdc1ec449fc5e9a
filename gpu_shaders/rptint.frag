#version 410
// RPTINT fragment stage (thesis 3.2, Fig. 3.7): the ray segment (scalar_front, scalar_back,
// thickness) interpolated over the projected tetrahedron, integrated by partial pre-integration
// (Moreland & Angel; thesis 2.1.1: zeta = exp(-(tau_f + tau_b) l / 2), alpha = 1 - zeta,
// C = Cb (psi - zeta) + Cf (1 - psi)) or, with INTEGRATION_AVERAGE, PT's averaging (eqs 2.2-2.3).
// N_CLIP > 0: the segment is cut to the half-spaces dot(plane.xyz, p) + plane.w >= 0 (view space:
// the clipping box's faces, the clipping plane, the near plane) along its own ray; the scalar is
// linear along the ray inside a tetrahedron, so the cut segment is exact.
// GRADIENTS (iso-surfaces, IPTINT's per-fragment method, thesis 3.3): each iso-value between the
// segment's ends is met at u = (iso - sf) / (sb - sf); it is Phong-lit with the normal
// mix(gradient_front, gradient_back, u) -- the grid's central differences interpolated linearly
// in the tetrahedron, the same normals and the same planar polygons as marching tetrahedra of
// the five tetrahedra of the cell. The segment is split there and pieces and surfaces are
// composited front to back; ISO_ONLY leaves the pieces out. Premultiplied RGBA out, blended
// (ONE, ONE_MINUS_SRC_ALPHA) back to front.
#ifdef PERSPECTIVE
#define VARYING noperspective in
#else
#define VARYING in
#endif
#ifdef CELL
in vec3 f_slab_lo;       // orthographic DVR, one triangle per cell (rptint.vert, core/render/rptint_cell.py)
in vec3 f_slab_hi;
in vec4 f_planes;
in float f_central;
flat in vec4 f_kink;
flat in vec4 f_plane_rate;
flat in vec4 f_plane_inv_rate;
flat in float f_rate;
#elif defined(SILHOUETTE)
in vec4 f_planes;        // orthographic DVR, one triangle per tetrahedron (rptint.vert)
in float f_scalar0;
flat in vec4 f_side;
flat in float f_gz;
#else
VARYING vec3 f_segment;  // PERSPECTIVE: the perspective-correct outputs come divided by w (rptint.vert)
#endif
#if defined(PERSPECTIVE) || N_CLIP > 0
VARYING vec3 f_front;
#endif
#ifdef PERSPECTIVE
VARYING vec3 f_back;     // scalar_back / w_back, 1 / w_back, 1 / w
#endif
#if N_CLIP > 0
uniform vec4 clip_plane[N_CLIP];
#endif
#ifdef GRADIENTS
VARYING vec3 f_gradient_front;
VARYING vec3 f_gradient_back;
#endif
out vec4 frag_colour;

#include "pt_integral.glsl"

// one piece of the ray: scalar from s0 to s1 over the length l
vec4 piece(float s0, float s1, float l) {
#ifdef ISO_ONLY
    return vec4(0.0);
#else
    return integrate(tf_at(s0), tf_at(s1), l);
#endif
}

#ifdef CELL
// the five tetrahedra's field at depth z along this pixel's ray: the central one's linear field
// plus a kink across each of its faces (core/render/rptint_cell.py)
float cell_field(float z) {
    return f_central + f_rate * z + dot(f_kink, min(f_planes + z * f_plane_rate, vec4(0.0)));
}
#endif

#ifdef GRADIENTS
#include "iso_lighting.glsl"
#endif

void main() {
#ifdef CELL
    // the cube's entry (front, zf) and exit (back, zb) depths: slab test per axis
    vec3 lo = f_slab_lo, hi = f_slab_hi;
    float zb = max(max(lo.x, lo.y), lo.z), zf = min(min(hi.x, hi.y), hi.z);
#if N_CLIP > 0
    for (int k = 0; k < N_CLIP; ++k) {  // view space; the point at depth z is f_front + (0, 0, z)
        float at = dot(clip_plane[k].xyz, f_front) + clip_plane[k].w;
        float rate = clip_plane[k].z;
        if (rate > 0.0) zb = max(zb, -at / rate);
        else if (rate < 0.0) zf = min(zf, -at / rate);
        else if (at < 0.0) zf = -1e30;
    }
#endif
    // the shading inside the branch, not after a discard: llvmpipe skips a branch no lane takes
    // (the fragments of the triangle outside the hexagon), it runs code after a discard for all
    if (zf > zb) {
#ifdef FRAGMENT_FLOOR
    frag_colour = vec4(0.001 * vec3(zf, zb, f_central), 0.001);  // bench probe: no shading
    return;
#endif
    // the central tetrahedron's part [cb, cf]: each face bounds it from below (rate >= 0) or above
    vec4 zc = -f_planes * f_plane_inv_rate;
    bvec4 lower = greaterThanEqual(f_plane_rate, vec4(0.0));
    vec4 lo4 = mix(vec4(-1e30), zc, lower), hi4 = mix(zc, vec4(1e30), lower);
    float cb = max(zb, max(max(lo4.x, lo4.y), max(lo4.z, lo4.w)));
    float cf = min(zf, min(min(hi4.x, hi4.y), min(hi4.z, hi4.w)));
    float sb = cell_field(zb);
    vec4 F = tf_at(cell_field(zf)), B = tf_at(sb);
    // inside the central tetrahedron every kink is off: its ends' scalars are f_c's. A ray that
    // misses it stays in one corner tetrahedron: the middle and back pieces get no length and
    // add exactly nothing (psi = zeta = 1 at zero depth), the front one ends at B; no branch,
    // whose two sides llvmpipe would both run
    bool miss = cf <= cb;
    vec4 C1 = tf_at(miss ? sb : f_central + f_rate * cf), C2 = tf_at(miss ? sb : f_central + f_rate * cb);
    if (miss) { cf = zb; cb = zb; }
    vec4 a = integrate(F, C1, zf - cf), b = integrate(C1, C2, cf - cb), c = integrate(C2, B, cb - zb);
    frag_colour = a + (1.0 - a.a) * (b + (1.0 - b.a) * c);
    } else discard;
#else
#ifdef SILHOUETTE
    // front = the deepest front-facing face plane, back = the shallowest back-facing one; a
    // pixel whose front is not above its back misses the tetrahedron (its triangle encloses it)
    float zf = min(min(f_side.x > 0.0 ? f_planes.x : 1e30, f_side.y > 0.0 ? f_planes.y : 1e30),
                   min(f_side.z > 0.0 ? f_planes.z : 1e30, f_side.w > 0.0 ? f_planes.w : 1e30));
    float zb = max(max(f_side.x < 0.0 ? f_planes.x : -1e30, f_side.y < 0.0 ? f_planes.y : -1e30),
                   max(f_side.z < 0.0 ? f_planes.z : -1e30, f_side.w < 0.0 ? f_planes.w : -1e30));
    if (zf <= zb) discard;
#ifdef FRAGMENT_FLOOR
    frag_colour = vec4(0.001 * vec3(zf, zb, f_scalar0), 0.001);  // bench probe: no shading
    return;
#endif
    float sf = f_scalar0 + f_gz * zf, sb = f_scalar0 + f_gz * zb, l = zf - zb;
#if N_CLIP > 0
    vec3 front = f_front + vec3(0.0, 0.0, zf);
#endif
    vec3 dir = vec3(0.0, 0.0, -1.0);
#else
#ifdef FRAGMENT_FLOOR
    frag_colour = vec4(0.001 * f_segment, 0.001);  // bench probe: raster + blend, no shading
    return;
#endif
#ifdef PERSPECTIVE
    float w = 1.0 / f_back.z, w_back = 1.0 / f_back.y;
    vec3 front = f_front * w;
    float sf = f_segment.x * w, sb = f_back.x * w_back;
    float l = length(front) * abs(w_back / max(-front.z, 1e-30) - 1.0);
    vec3 dir = front / max(length(front), 1e-30);
#else
    float sf = f_segment.x, sb = f_segment.y, l = max(f_segment.z, 0.0);
#if N_CLIP > 0
    vec3 front = f_front;
#endif
    vec3 dir = vec3(0.0, 0.0, -1.0);
#endif
#endif
#ifdef GRADIENTS
#ifdef PERSPECTIVE
    vec3 gf = f_gradient_front * w, gb = f_gradient_back * w_back;
#else
    vec3 gf = f_gradient_front, gb = f_gradient_back;
#endif
#endif
#if N_CLIP > 0
    float t0 = 0.0, t1 = l;
    for (int k = 0; k < N_CLIP; ++k) {
        float at = dot(clip_plane[k].xyz, front) + clip_plane[k].w;  // at the front point
        float rate = dot(clip_plane[k].xyz, dir);                      // along the ray
        if (rate > 0.0) t0 = max(t0, -at / rate);
        else if (rate < 0.0) t1 = min(t1, -at / rate);
        else if (at < 0.0) t1 = -1.0;
    }
    if (t1 < t0) discard;
    vec2 u = l > 0.0 ? vec2(t0, t1) / l : vec2(0.0, 1.0);
    float s0 = mix(sf, sb, u.x), s1 = mix(sf, sb, u.y);
    sf = s0; sb = s1; l = t1 - t0;
#ifdef GRADIENTS
    vec3 g0 = mix(gf, gb, u.x), g1 = mix(gf, gb, u.y);
    gf = g0; gb = g1;
#endif
#endif
#ifdef GRADIENTS
    // crossings near to far without arrays or sorting: the scalar is monotonic along the segment
    // and the iso-values ascend, so the ray meets them ascending when sb > sf, else descending
    bool rising = sb > sf;
    vec4 acc = vec4(0.0);
    float done = 0.0;  // fraction of the segment composited so far
    for (int kk = 0; kk < N_ISO; ++kk) {
        int k = rising ? kk : N_ISO - 1 - kk;
        float u_iso = (iso_value[k] - sf) / (sb - sf);
        if (sb != sf && u_iso > 0.0 && u_iso < 1.0) {
            acc += (1.0 - acc.a) * piece(mix(sf, sb, done), iso_value[k], (u_iso - done) * l);
            acc += (1.0 - acc.a) * lit_surface(mix(gf, gb, u_iso), -dir, iso_rgba[k]);
            done = u_iso;
        }
    }
#ifdef ISO_ONLY
    if (acc.a <= 0.0) discard;
#endif
    frag_colour = acc + (1.0 - acc.a) * piece(mix(sf, sb, done), sb, (1.0 - done) * l);
#else
    frag_colour = piece(sf, sb, l);
#endif
#endif
}
