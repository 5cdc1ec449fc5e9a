// the ray integral of one segment (included by hapt.frag, ptint_step2.frag, rptint.frag,
// rptint_cast.frag): the transfer
// function looked up at a normalised scalar, and partial pre-integration (Moreland & Angel;
// thesis 2.1.1: zeta = exp(-(tau_f + tau_b) l / 2), alpha = 1 - zeta, C = Cb (psi - zeta) +
// Cf (1 - psi)) or, with INTEGRATION_AVERAGE, PT's averaging (eqs 2.2-2.3). psi from the 2-D
// table psi_texture or, with PSI_SERIES, from its series (psi_series.glsl).
uniform sampler2D tf_texture;
uniform sampler2D psi_texture;
uniform float tf_size;
uniform float psi_size;

vec4 tf_at(float s) {
    return texture(tf_texture, vec2((clamp(s, 0.0, 1.0) * (tf_size - 1.0) + 0.5) / tf_size, 0.5));
}

#ifdef PSI_SERIES
#include "psi_series.glsl"
#endif

// the integral over a length l between the TF samples F (front) and B (back)
vec4 integrate(vec4 F, vec4 B, float l) {
    vec2 depth = vec2(F.a, B.a) * l;
    float zeta = exp(-0.5 * (depth.x + depth.y));
#ifdef INTEGRATION_AVERAGE
    return vec4(0.5 * (F.rgb + B.rgb) * (1.0 - zeta), 1.0 - zeta);
#else
#ifdef PSI_SERIES
    float psi = psi_series(depth.x, depth.y);
#else
    float psi = texture(psi_texture, depth / (1.0 + depth) + 0.5 / psi_size).r;
#endif
    return vec4(B.rgb * (psi - zeta) + F.rgb * (1.0 - psi), 1.0 - zeta);
#endif
}

