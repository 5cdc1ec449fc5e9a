#version 430
// HAPT fragment stage (thesis 3.4 "Ray Integration"): the ray integral over the segment
// (scalar_front, scalar_back, thickness) interpolated from the triangle's vertices.
// INTEGRATION_AVERAGE: the averaging of PT (thesis eqs 2.2-2.3); otherwise partial
// pre-integration (Moreland & Angel; thesis 2.1.1):
//   zeta = exp(-(tau_f + tau_b) l / 2), alpha = 1 - zeta, C = Cb (psi - zeta) + Cf (1 - psi).
// ISO_IN_DVR: the integral is split at each iso-value crossed by the segment (the scalar is
// linear along the ray inside a cell) and the cell's shaded iso-surface colours are composited
// between the pieces, back to front, so DVR and iso-surfaces are ordered exactly inside the cell.
// Output: premultiplied RGBA, blended with (ONE, ONE_MINUS_SRC_ALPHA) back to front.
in vec3 f_segment;
#ifdef PERSPECTIVE
in vec3 f_front;
noperspective in vec2 f_back;
#endif
#ifdef ISO_IN_DVR
flat in vec4 f_iso_colour[4];
uniform int n_iso;
uniform float iso_value[4];
#endif
uniform sampler2D tf_texture;
uniform sampler2D psi_texture;
uniform float tf_size;
uniform float psi_size;
out vec4 frag_colour;

vec4 transfer(float s) {
    return texture(tf_texture, vec2(clamp(s, 0.0, 1.0) * (tf_size - 1.0) / tf_size + 0.5 / tf_size, 0.5));
}

vec4 segment(float sf, float sb, float l) {
    vec4 F = transfer(sf);
    vec4 B = transfer(sb);
    float tf = F.a * l;
    float tb = B.a * l;
#ifdef INTEGRATION_AVERAGE
    float alpha = 1.0 - exp(-0.5 * (tf + tb));
    return vec4(0.5 * (F.rgb + B.rgb) * alpha, alpha);
#else
    float zeta = exp(-0.5 * (tf + tb));
    vec2 gamma = vec2(tf / (1.0 + tf), tb / (1.0 + tb));
    float psi = texture(psi_texture, gamma + 0.5 / psi_size).r;
    return vec4(B.rgb * (psi - zeta) + F.rgb * (1.0 - psi), 1.0 - zeta);
#endif
}

void main() {
    float sf = f_segment.x, sb = f_segment.y, l = max(f_segment.z, 0.0);
#ifdef PERSPECTIVE
    // exact along this pixel's eye ray (see hapt_dvr.geom); orthographic: the interpolated
    // values are exact already (everything is affine in screen space)
    float w_back = 1.0 / f_back.y;
    sb = f_back.x * w_back;
    l = length(f_front) * abs(w_back / max(-f_front.z, 1e-30) - 1.0);
#endif
#ifdef ISO_IN_DVR
    // crossings u in (0, 1) from the front, sorted far to near
    float u[4];
    vec4 col[4];
    int n = 0;
    float ds = sb - sf;
    for (int k = 0; k < n_iso; ++k) {
        float t = ds != 0.0 ? (iso_value[k] - sf) / ds : -1.0;
        if (t > 0.0 && t < 1.0) { u[n] = t; col[n] = f_iso_colour[k]; ++n; }
    }
    for (int i = 1; i < n; ++i) {  // insertion sort, descending u
        float key = u[i]; vec4 kc = col[i]; int j = i - 1;
        while (j >= 0 && u[j] < key) { u[j + 1] = u[j]; col[j + 1] = col[j]; --j; }
        u[j + 1] = key; col[j + 1] = kc;
    }
    vec4 acc = vec4(0.0);
    float prev = 1.0;
    for (int i = 0; i < n; ++i) {
        vec4 piece = segment(mix(sf, sb, u[i]), mix(sf, sb, prev), (prev - u[i]) * l);
        acc = piece + (1.0 - piece.a) * acc;
        acc = col[i] + (1.0 - col[i].a) * acc;
        prev = u[i];
    }
    vec4 first = segment(sf, mix(sf, sb, prev), prev * l);
    frag_colour = first + (1.0 - first.a) * acc;
#elif defined(FRAGMENT_FLOOR)
    frag_colour = vec4(0.001 * f_segment, 0.001);  // bench probe: raster + blend, no shading
#else
    frag_colour = segment(sf, sb, l);
#endif
}
