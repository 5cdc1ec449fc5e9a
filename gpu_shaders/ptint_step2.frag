#version 410
// PTINT / IPTINT step 2, fragment stage (thesis 3.3 "Rendering Iso-surfaces"; appendix D):
// the colour of the ray segment (scalar_front, scalar_back, thickness) interpolated by the
// rasteriser over the tetrahedron's triangle fan.
// INTEGRATION_AVERAGE ("Basic", the PT of thesis eqs 2.2-2.3): alpha = 1 - exp(-(tau_f + tau_b)
// l / 2), colour = the mean of the two TF colours times alpha. Otherwise ("+INT") partial
// pre-integration (Moreland & Angel; thesis 2.1.1): zeta = exp(-(tau_f + tau_b) l / 2),
// alpha = 1 - zeta, C = Cb (psi - zeta) + Cf (1 - psi).
// GRADIENTS (IPTINT, "+ISO"): every iso-value between scalar_front and scalar_back is a crossing
// of the iso-surface at u = (iso - sf) / (sb - sf) along the segment; it is Phong-shaded with the
// normal mix(gradient_front, gradient_back, u) (the weight is where the surface lies between
// the ray's entry and exit, thesis 3.3), two-sided. The segment integral is split at the
// crossings and the premultiplied surface colours composited between the pieces, back to front
// (DVR + ISO). ISO_ONLY: the pieces are left out (strictly indirect rendering).
// Output: premultiplied RGBA, blended with (ONE, ONE_MINUS_SRC_ALPHA) back to front.
in vec3 f_segment;
#ifdef PERSPECTIVE
in vec3 f_front;  // view-space front point
in vec2 f_back;   // (scalar_back, 1) * w_front / w_back (ptint_step2.vert)
#endif
#ifdef GRADIENTS
in vec3 f_gradient_front;
in vec3 f_gradient_back;  // * w_front / w_back in perspective
#include "iso_lighting.glsl"
#endif
out vec4 frag_colour;

#include "pt_integral.glsl"

vec4 segment(float sf, float sb, float l) {
#ifdef ISO_ONLY
    return vec4(0.0);
#else
    return integrate(tf_at(sf), tf_at(sb), l);
#endif
}

void main() {
    float sf = f_segment.x, sb = f_segment.y, l = max(f_segment.z, 0.0);
#ifdef PERSPECTIVE
    float q = f_back.y;  // w_front / w_back along this pixel's eye ray
    sb = f_back.x / q;
    l = length(f_front) * max(1.0 / q - 1.0, 0.0);
    vec3 to_eye = normalize(-f_front);
#else
    vec3 to_eye = vec3(0.0, 0.0, 1.0);
#endif
#ifdef GRADIENTS
    vec3 gf = f_gradient_front;
#ifdef PERSPECTIVE
    vec3 gb = f_gradient_back / q;
#else
    vec3 gb = f_gradient_back;
#endif
    // Crossings near to far without arrays or sorting (cheap on a CPU rasteriser): the scalar
    // is monotonic along the segment and the iso-values are sorted ascending, so they are met
    // in ascending order when sb > sf and in descending order otherwise. Composited front to
    // back inside the fragment: pieces of the segment and surfaces alternately.
    float lo = min(sf, sb), hi = max(sf, sb);
    bool crossed = false;
    for (int k = 0; k < N_ISO; ++k) crossed = crossed || (iso_value[k] > lo && iso_value[k] < hi);
    if (!crossed) {
#ifdef ISO_ONLY
        discard;
#else
        frag_colour = segment(sf, sb, l);
        return;
#endif
    }
    bool rising = sb > sf;
    float ds = sb - sf;
    vec4 acc = vec4(0.0);
    float prev = 0.0;
    for (int kk = 0; kk < N_ISO; ++kk) {
        float value = rising ? iso_value[kk] : iso_value[N_ISO - 1 - kk];
        float t = (value - sf) / ds;
        if (t > 0.0 && t < 1.0) {
            vec4 piece = segment(mix(sf, sb, prev), value, (t - prev) * l);
            acc += (1.0 - acc.a) * piece;
            vec4 surface = lit_surface(mix(gf, gb, t), to_eye, rising ? iso_rgba[kk] : iso_rgba[N_ISO - 1 - kk]);
            acc += (1.0 - acc.a) * surface;
            prev = t;
        }
    }
    vec4 last = segment(mix(sf, sb, prev), sb, (1.0 - prev) * l);
    frag_colour = acc + (1.0 - acc.a) * last;
#else
    frag_colour = segment(sf, sb, l);
#endif
}
