#version 410
// HAPT fragment stage (thesis 3.4 "Ray Integration"): the ray integral over the segment
// (scalar_front, scalar_back, thickness) interpolated from the triangle's vertices.
// INTEGRATION_AVERAGE: the averaging of PT (thesis eqs 2.2-2.3); otherwise partial
// pre-integration (Moreland & Angel; thesis 2.1.1):
//   zeta = exp(-(tau_f + tau_b) l / 2), alpha = 1 - zeta, C = Cb (psi - zeta) + Cf (1 - psi).
// ISO_IN_DVR: the integral is split at each iso-value crossed by the segment (the scalar is
// linear along the ray inside a cell) and the cell's shaded iso-surface colours are composited
// between the pieces, so DVR and iso-surfaces are ordered exactly inside the cell. No local
// arrays, no sorting: the scalar is monotonic along the segment and the N_ISO iso-values
// (a compile-time count) are sorted ascending, so the ray meets them in ascending order when
// sb > sf and in descending order otherwise; one unrolled loop visits them front to back
// (constant indices only) and composites pieces and surfaces front to back inside the fragment.
// The pieces' inner ends lie on iso-values, whose TF samples are uniforms (iso_transfer): the
// whole split costs the two TF lookups of a plain segment plus one psi lookup per piece.
// SILHOUETTE (orthographic DVR, hapt_silhouette.geom): the segment comes from the four face
// planes' depths at this pixel instead: front = the deepest front-facing plane, back = the
// shallowest back-facing one, the scalar linear in depth along the ray; a fragment whose front
// is not above its back lies outside the cell's projection (its triangle encloses the cell's
// quad) and is discarded before any lookup.
// Output: premultiplied RGBA, blended with (ONE, ONE_MINUS_SRC_ALPHA) back to front.
#ifdef SILHOUETTE
in vec4 f_planes;
in float f_scalar0;
flat in vec4 f_side;
flat in float f_gz;
#else
in vec3 f_segment;
#endif
#ifdef PERSPECTIVE
in vec3 f_front;  // view-space front point
in vec2 f_back;   // (scalar_back, 1) * w_front / w_back (hapt_dvr.geom)
#endif
#ifdef ISO_IN_DVR
flat in vec4 f_iso_colour[N_ISO];  // premultiplied, shaded (hapt_dvr.geom)
uniform float iso_value[N_ISO];     // normalised, ascending
uniform vec4 iso_transfer[N_ISO];   // the transfer function at each iso-value (CPU, exact)
#endif
out vec4 frag_colour;

// tf_texture: the TF finely resampled and unfiltered (core.render.common.fine_tf_texture), or
// the table itself, linearly filtered; the same lookup (tf_at) serves both
#include "pt_integral.glsl"

vec4 segment(float sf, float sb, float l) { return integrate(tf_at(sf), tf_at(sb), l); }

void main() {
#ifdef SILHOUETTE
    float zf = min(min(f_side.x > 0.0 ? f_planes.x : 1e30, f_side.y > 0.0 ? f_planes.y : 1e30),
                   min(f_side.z > 0.0 ? f_planes.z : 1e30, f_side.w > 0.0 ? f_planes.w : 1e30));
    float zb = max(max(f_side.x < 0.0 ? f_planes.x : -1e30, f_side.y < 0.0 ? f_planes.y : -1e30),
                   max(f_side.z < 0.0 ? f_planes.z : -1e30, f_side.w < 0.0 ? f_planes.w : -1e30));
    if (zf <= zb) discard;
    float sf = f_scalar0 + f_gz * zf, sb = f_scalar0 + f_gz * zb, l = zf - zb;
#else
    float sf = f_segment.x, sb = f_segment.y, l = max(f_segment.z, 0.0);
#endif
#ifdef PERSPECTIVE
    // exact along this pixel's eye ray (see hapt_dvr.geom): the back point is the front point
    // scaled by w_back / w_front = 1 / q; orthographic: the interpolated values are exact
    // already (everything is affine in screen space)
    float q = f_back.y;
    sb = f_back.x / q;
    l = length(f_front) * max(1.0 / q - 1.0, 0.0);
#endif
#ifdef ISO_IN_DVR
    float lo = min(sf, sb), hi = max(sf, sb);
    bool crossed = false;
    for (int k = 0; k < N_ISO; ++k) crossed = crossed || (iso_value[k] > lo && iso_value[k] < hi);
    vec4 F = tf_at(sf), B = tf_at(sb);
    if (!crossed) {  // most fragments: one plain segment
        frag_colour = integrate(F, B, l);
        return;
    }
    bool rising = sb > sf;
    float ds = sb - sf;  // != 0: some iso-value lies strictly between sf and sb
    vec4 acc = vec4(0.0);
    float prev = 0.0;    // front end of the next piece, as a fraction of the segment
    vec4 front = F;      // the TF there: only the segment's two ends need texture lookups
    for (int kk = 0; kk < N_ISO; ++kk) {
        float value = rising ? iso_value[kk] : iso_value[N_ISO - 1 - kk];
        float t = (value - sf) / ds;
        if (t > 0.0 && t < 1.0) {
            vec4 at_iso = rising ? iso_transfer[kk] : iso_transfer[N_ISO - 1 - kk];
            vec4 piece = integrate(front, at_iso, (t - prev) * l);
            front = at_iso;
            acc += (1.0 - acc.a) * piece;
            acc += (1.0 - acc.a) * (rising ? f_iso_colour[kk] : f_iso_colour[N_ISO - 1 - kk]);
            prev = t;
        }
    }
    vec4 last = integrate(front, B, (1.0 - prev) * l);
    frag_colour = acc + (1.0 - acc.a) * last;
#elif defined(FRAGMENT_FLOOR)
    frag_colour = vec4(0.001 * vec3(sf, sb, l), 0.001);  // bench probe: raster + blend, no shading
#else
    frag_colour = segment(sf, sb, l);
#endif
}
