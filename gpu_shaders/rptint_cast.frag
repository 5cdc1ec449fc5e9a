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

void main() {
    vec3 O = near_index * vec3(gl_FragCoord.xy, 1.0);
#ifdef PERSPECTIVE
    vec3 D = (O - eye_index) / length(near_view * vec3(gl_FragCoord.xy, 1.0));
#else
    vec3 D = ray_direction;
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
        vec4 a = integrate(F, C1, ci), b = integrate(C1, C2, co - ci), e = integrate(C2, B, len - co);
        acc += (1.0 - acc.a) * (a + (1.0 - a.a) * (b + (1.0 - b.a) * e));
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
    frag_colour = acc;
    } else discard;
}
