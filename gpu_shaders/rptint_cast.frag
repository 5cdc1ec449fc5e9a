#version 410
// RPTINT brick casting, fragment stage (core/render/rptint_cast.py): the ray of this pixel is
// cast through the cells of one unit (rptint_cast.vert), cell after cell front to back (a 3-D
// DDA), and in each cell through its five tetrahedra exactly as the cell path does it
// (rptint.frag CELL, core/render/rptint_cell.py): the field along the ray is the central
// tetrahedron's linear field plus one kink per central face, so a ray meets at most three
// pieces (a corner tetrahedron, the central one, another corner one), each integrated by
// partial pre-integration (pt_integral.glsl) and composited front to back; the unit's result
// is blended back to front over the units drawn before it (ONE, ONE_MINUS_SRC_ALPHA).
// Index space: cell c spans [c, c + 1]; the ray is O + t D, t the view-space distance from the
// near plane (t >= 0), D in index units per view unit.
// N_CLIP > 0: the ray is cut to the index-space half-spaces dot(plane.xyz, p) + plane.w >= 0
// (the clipping box's faces, the clipping plane, the near and far planes).
// CAST_SKIP: a cell whose 8 scalars all lie outside opaque_range adds nothing (its field stays
// within its corners' range, where the TF has no attenuation) and is not integrated.
// GRADIENTS (iso-surfaces, as rptint.frag's: IPTINT's per-fragment crossings of the five
// tetrahedra's linear fields, the same planar polygons as marching tetrahedra): each iso-value
// a piece's scalar crosses is met there and Phong-lit with the grid's gradient -- the central
// differences at the cell's corners (one-sided at the grid's border) interpolated in the
// tetrahedron, which is again the central tetrahedron's linear field plus a kink per face --
// and the piece is split there; ISO_ONLY leaves the pieces out. A cell holding no iso-value is
// skipped when the TF is transparent in it (always, with ISO_ONLY).

flat in ivec3 f_lo;
flat in ivec3 f_hi;

uniform sampler3D scalars;     // the corner texture
uniform vec2 scalar_map;      // normalised scalar = texel * x + y
uniform ivec3 tex_origin;     // the grid point of texel (0, 0, 0)
uniform mat3 near_index;      // (gl_FragCoord.xy, 1) -> the index-space point of the pixel on the near plane
#ifdef PERSPECTIVE
uniform mat3 near_view;       // ... and its view-space point (the eye at the origin)
uniform vec3 eye_index;
#else
uniform vec3 ray_direction;   // D
#endif
uniform vec3 edge_on;         // 1 on axes whose faces are edge-on (orthographic): no slab test there,
                              // the rasteriser's edge rule decides the pixels on them
uniform vec2 opaque_range;    // CAST_SKIP: normalised scalars outside which the TF is transparent
#if N_CLIP > 0
uniform vec4 clip_plane[N_CLIP];
#endif
#ifdef GRADIENTS
uniform ivec3 grid_points;      // nx, ny, nz of the whole grid (its border: one-sided differences)
uniform mat3 gradient_to_view;  // index-space differences -> view-space gradient
#include "iso_lighting.glsl"
#endif
out vec4 frag_colour;

#include "pt_integral.glsl"

// per parity (the five tetrahedra of core/volume/tetrahedralize.py's split): with the corner
// scalars gathered as E = (s0, s3, s5, s6) and O = (s1, s2, s4, s7), the central tetrahedron's
// corners are E (parity 0) or O (parity 1) and the corner tetrahedra's tips the others, in
// that order; CAST_FIELD_p * central = (g, h), its linear field f_c(q) = h + g . q at local q;
// CAST_KINK_p * central - tips = the kinks k_u = f_c(tip_u) - s(tip_u); the central faces'
// planes plane_u(q) = CAST_OFFSET_p - CAST_SIGMA_p * q (0 on the face, -1 at the tip)
const mat4 FIELD0 = CAST_FIELD_0, FIELD1 = CAST_FIELD_1;
const mat4 KINK0 = CAST_KINK_0, KINK1 = CAST_KINK_1;
const mat3x4 SIGMA0 = CAST_SIGMA_0, SIGMA1 = CAST_SIGMA_1;
const vec4 OFFSET0 = CAST_OFFSET_0, OFFSET1 = CAST_OFFSET_1;

// the corner texture (core/render/rptint_cast.py corner_blocks): texel p holds the scalars of
// points p, p + x, p + y, p + x + y
vec4 corners_at(ivec3 p) { return texelFetch(scalars, p, 0) * scalar_map.x + scalar_map.y; }

float max4(vec4 v) { return max(max(v.x, v.y), max(v.z, v.w)); }
float min4(vec4 v) { return min(min(v.x, v.y), min(v.z, v.w)); }

vec4 inverse_capped(vec4 v) {
    return clamp(mix(vec4(1e30), 1.0 / v, notEqual(v, vec4(0.0))), vec4(-1e30), vec4(1e30));
}

#ifdef GRADIENTS
// the cell's gradient field, per component the central linear part (g, h) and the kinks
struct CellGradient { vec4 gh[3]; vec4 kink[3]; };

// central differences at the 8 corners of the cell at c (texel p of the corner texture, holding
// corners 0-3 in lower and 4-7 in upper), gathered per parity as the scalars are
CellGradient cell_gradient(ivec3 c, ivec3 p, vec4 lower, vec4 upper, bool p0) {
    ivec3 top = textureSize(scalars, 0) - 1;
    // the points one beyond the cell: x - 1 and x + 2 (rows y, y + 1; layers z, z + 1), ...
    vec4 a0 = corners_at(clamp(p - ivec3(1, 0, 0), ivec3(0), top)), a1 = corners_at(clamp(p + ivec3(-1, 0, 1), ivec3(0), top));
    vec4 b0 = corners_at(clamp(p + ivec3(1, 0, 0), ivec3(0), top)), b1 = corners_at(clamp(p + ivec3(1, 0, 1), ivec3(0), top));
    vec4 xm = vec4(a0.x, a0.z, a1.x, a1.z), xp = vec4(b0.y, b0.w, b1.y, b1.w);  // corners 0 2 4 6 / 1 3 5 7
    a0 = corners_at(clamp(p - ivec3(0, 1, 0), ivec3(0), top)); a1 = corners_at(clamp(p + ivec3(0, -1, 1), ivec3(0), top));
    b0 = corners_at(clamp(p + ivec3(0, 1, 0), ivec3(0), top)); b1 = corners_at(clamp(p + ivec3(0, 1, 1), ivec3(0), top));
    vec4 ym = vec4(a0.x, a0.y, a1.x, a1.y), yp = vec4(b0.z, b0.w, b1.z, b1.w);  // corners 0 1 4 5 / 2 3 6 7
    vec4 zm = corners_at(clamp(p - ivec3(0, 0, 1), ivec3(0), top)), zp = corners_at(clamp(p + ivec3(0, 0, 2), ivec3(0), top));
    vec4 sx0 = vec4(lower.x, lower.z, upper.x, upper.z), sx1 = vec4(lower.y, lower.w, upper.y, upper.w);
    vec4 sy0 = vec4(lower.x, lower.y, upper.x, upper.y), sy1 = vec4(lower.z, lower.w, upper.z, upper.w);
    vec4 gx0 = c.x >= 1 ? 0.5 * (sx1 - xm) : sx1 - sx0, gx1 = c.x + 2 < grid_points.x ? 0.5 * (xp - sx0) : sx1 - sx0;
    vec4 gy0 = c.y >= 1 ? 0.5 * (sy1 - ym) : sy1 - sy0, gy1 = c.y + 2 < grid_points.y ? 0.5 * (yp - sy0) : sy1 - sy0;
    vec4 gz0 = c.z >= 1 ? 0.5 * (upper - zm) : upper - lower, gz1 = c.z + 2 < grid_points.z ? 0.5 * (zp - lower) : upper - lower;
    // even corners 0 3 5 6, odd 1 2 4 7
    vec4 even[3] = vec4[3](vec4(gx0.x, gx1.y, gx1.z, gx0.w), vec4(gy0.x, gy1.y, gy0.w, gy1.z), vec4(gz0.x, gz0.w, gz1.y, gz1.z));
    vec4 odd[3] = vec4[3](vec4(gx1.x, gx0.y, gx0.z, gx1.w), vec4(gy0.y, gy1.x, gy0.z, gy1.w), vec4(gz0.y, gz0.z, gz1.x, gz1.w));
    CellGradient g;
    for (int k = 0; k < 3; ++k) {
        vec4 central = p0 ? even[k] : odd[k], tips = p0 ? odd[k] : even[k];
        g.gh[k] = (p0 ? FIELD0 : FIELD1) * central;
        g.kink[k] = (p0 ? KINK0 : KINK1) * central - tips;
    }
    return g;
}

// the view-space gradient at local point q, central-face planes `plane` there
vec3 gradient_at(CellGradient g, vec3 q, vec4 plane) {
    vec4 off = min(plane, vec4(0.0));
    vec3 d = vec3(g.gh[0].w + dot(g.gh[0].xyz, q) + dot(g.kink[0], off),
                  g.gh[1].w + dot(g.gh[1].xyz, q) + dot(g.kink[1], off),
                  g.gh[2].w + dot(g.gh[2].xyz, q) + dot(g.kink[2], off));
    return gradient_to_view * d;
}

// composite over acc one piece of the ray in a cell, from t_a to t_b (relative to the cell's t0;
// scalar s0 -> s1, TF T0 -> T1), split at the iso-values it crosses, each surface lit
void iso_piece(inout vec4 acc, float s0, float s1, vec4 T0, vec4 T1, float t_a, float t_b, CellGradient g,
               vec3 q0, vec3 D, vec4 plane0, vec4 rate, vec3 to_eye) {
    bool rising = s1 > s0;
    float l = t_b - t_a, done = 0.0;
    vec4 T = T0;
    for (int kk = 0; kk < N_ISO; ++kk) {
        int k = rising ? kk : N_ISO - 1 - kk;
        float u = (iso_value[k] - s0) / (s1 - s0);
        if (s1 != s0 && u > 0.0 && u < 1.0) {
#ifndef ISO_ONLY
            vec4 Ti = tf_at(iso_value[k]);
            acc += (1.0 - acc.a) * integrate(T, Ti, (u - done) * l);
            T = Ti;
#endif
            float t = t_a + u * l;
            acc += (1.0 - acc.a) * lit_surface(gradient_at(g, q0 + t * D, plane0 + rate * t), to_eye, iso_rgba[k]);
            done = u;
        }
    }
#ifndef ISO_ONLY
    acc += (1.0 - acc.a) * integrate(T, T1, (1.0 - done) * l);
#endif
}
#endif

void main() {
    vec3 O = near_index * vec3(gl_FragCoord.xy, 1.0);
#ifdef PERSPECTIVE
    vec3 view_ray = near_view * vec3(gl_FragCoord.xy, 1.0);
    vec3 D = (O - eye_index) / length(view_ray);
    vec3 to_eye = -normalize(view_ray);
#else
    vec3 D = ray_direction;
    vec3 to_eye = vec3(0.0, 0.0, 1.0);
#endif
    bvec3 moving = notEqual(D, vec3(0.0));
    vec3 inv = clamp(mix(vec3(1e30), 1.0 / D, moving), vec3(-1e30), vec3(1e30));
    // the unit's slab test
    vec3 ta = (vec3(f_lo) - O) * inv, tb = (vec3(f_hi) - O) * inv;
    vec3 t_lo = mix(min(ta, tb), vec3(-1e30), edge_on), t_hi = mix(max(ta, tb), vec3(1e30), edge_on);
    float t_in = max(max(t_lo.x, t_lo.y), max(t_lo.z, 0.0));
    float t_out = min(min(t_hi.x, t_hi.y), t_hi.z);
#if N_CLIP > 0
    for (int k = 0; k < N_CLIP; ++k) {
        float at = dot(clip_plane[k].xyz, O) + clip_plane[k].w;
        float rate = dot(clip_plane[k].xyz, D);
        if (rate > 0.0) t_in = max(t_in, -at / rate);
        else if (rate < 0.0) t_out = min(t_out, -at / rate);
        else if (at < 0.0) t_out = -1e30;
    }
#endif
    // the shading inside the branch, not after a discard: llvmpipe skips a branch no lane takes
    if (t_out > t_in) {
    // the central faces' change per unit t, per parity
    vec4 rate0 = -(SIGMA0 * D), rate1 = -(SIGMA1 * D);
    vec4 inv_rate0 = inverse_capped(rate0), inv_rate1 = inverse_capped(rate1);
    // the first cell: where the ray is just past t_in (1e-4 cell along its fastest axis)
    float nudge = 1e-4 / max(max(abs(D.x), abs(D.y)), abs(D.z));
    ivec3 c = clamp(ivec3(floor(O + (t_in + nudge) * D)), f_lo, f_hi - 1);
    ivec3 step_by = ivec3(sign(D));
    vec3 far_side = vec3(greaterThan(D, vec3(0.0)));
    vec4 acc = vec4(0.0), F = vec4(0.0);
    bool have_front = false;  // F holds the TF at t0
    float t0 = t_in;
    for (int it = 0; it < MAX_STEPS; ++it) {
        // this cell's part of the ray, [t0, t1]
        vec3 t_next = mix(vec3(1e30), (vec3(c) + far_side - O) * inv, moving);
        float t1 = max(t0, min(min(t_next.x, t_next.y), min(t_next.z, t_out)));
        ivec3 p = c - tex_origin;
        float len = t1 - t0;
        vec4 lower4 = corners_at(p), upper4 = corners_at(p + ivec3(0, 0, 1));  // corners 0-3, 4-7
        vec4 even = vec4(lower4.x, lower4.w, upper4.y, upper4.z), odd = vec4(lower4.y, lower4.z, upper4.x, upper4.w);
#ifdef CAST_SKIP
        vec4 lo8 = min(even, odd), hi8 = max(even, odd);
        bool clear = max4(hi8) < opaque_range.x || min4(lo8) > opaque_range.y;
#ifdef GRADIENTS
        bool holds_iso = false;
        for (int k = 0; k < N_ISO; ++k)
            holds_iso = holds_iso || (iso_value[k] >= min4(lo8) && iso_value[k] <= max4(hi8));
        clear = clear && !holds_iso;
#endif
        if (!clear) {
#endif
        bool p0 = ((c.x + c.y + c.z) & 1) == 0;
        vec4 central = p0 ? even : odd, tips = p0 ? odd : even;
        vec4 gh = (p0 ? FIELD0 : FIELD1) * central;
        vec4 kink = (p0 ? KINK0 : KINK1) * central - tips;
        vec3 q0 = O + t0 * D - vec3(c);
        vec4 plane0 = (p0 ? OFFSET0 : OFFSET1) - (p0 ? SIGMA0 : SIGMA1) * q0;
        vec4 rate = p0 ? rate0 : rate1;
        float f0 = gh.w + dot(gh.xyz, q0), f_rate = dot(gh.xyz, D);
        float sb = f0 + f_rate * len + dot(kink, min(plane0 + rate * len, vec4(0.0)));
        // the TF at the entry: the last cell's exit, unless it was skipped (or this is the first)
        if (!have_front) F = tf_at(f0 + dot(kink, min(plane0, vec4(0.0))));
        vec4 B = tf_at(sb);
        // the central tetrahedron's part [ci, co] (relative to t0): each face bounds it from
        // below (rate >= 0) or above; a ray that misses it stays in one corner tetrahedron
        vec4 zc = -plane0 * (p0 ? inv_rate0 : inv_rate1);
        bvec4 lower = greaterThanEqual(rate, vec4(0.0));
        float ci = max(0.0, max4(mix(vec4(-1e30), zc, lower)));
        float co = min(len, min4(mix(zc, vec4(1e30), lower)));
        bool miss = co <= ci;
        vec4 C1 = tf_at(miss ? sb : f0 + f_rate * ci), C2 = tf_at(miss ? sb : f0 + f_rate * co);
        if (miss) { ci = len; co = len; }
#ifdef GRADIENTS
        CellGradient g;
        if (holds_iso) g = cell_gradient(c, p, lower4, upper4, p0);
        float s1 = miss ? sb : f0 + f_rate * ci, s2 = miss ? sb : f0 + f_rate * co;
        iso_piece(acc, f0 + dot(kink, min(plane0, vec4(0.0))), s1, F, C1, 0.0, ci, g, q0, D, plane0, rate, to_eye);
        iso_piece(acc, s1, s2, C1, C2, ci, co, g, q0, D, plane0, rate, to_eye);
        iso_piece(acc, s2, sb, C2, B, co, len, g, q0, D, plane0, rate, to_eye);
#else
        vec4 a = integrate(F, C1, ci), b = integrate(C1, C2, co - ci), e = integrate(C2, B, len - co);
        acc += (1.0 - acc.a) * (a + (1.0 - a.a) * (b + (1.0 - b.a) * e));
#endif
        F = B;
        have_front = true;
#ifdef CAST_SKIP
        } else have_front = false;
#endif
        t0 = t1;
        if (t0 >= t_out) break;
        // the next cell: across the nearest face
        if (t_next.x <= t_next.y && t_next.x <= t_next.z) c.x += step_by.x;
        else if (t_next.y <= t_next.z) c.y += step_by.y;
        else c.z += step_by.z;
        if (any(lessThan(c, f_lo)) || any(greaterThanEqual(c, f_hi))) break;
    }
#ifdef ISO_ONLY
    if (acc.a <= 0.0) discard;
#endif
    frag_colour = acc;
    } else discard;
}
