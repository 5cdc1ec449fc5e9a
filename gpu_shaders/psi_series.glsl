// psi from its series (included by rptint.frag and hapt.frag under PSI_SERIES)
// psi = int_0^1 exp(-a(t)) dt, a(t) = p t + q t^2 (p = D_f, q = (D_b - D_f) / 2; D = tau l, the
// optical depths at the two ends), by the Taylor series of exp to the 5th power of a:
// psi ~ sum_n (-1)^n I_n / n!, I_n = int_0^1 a^n dt = sum_k C(n, k) p^k q^(n-k) / (2n - k + 1).
// a rises from 0 to (D_f + D_b) / 2; the renderers (RPTINT, HAPT) compile this in only in the
// frames where every segment has D_f + D_b <= 1 (core/render/common.py PSI_SERIES_MAX), so
// a <= 1/2 and the remainder is below
// a^6 / 6! <= 2.2e-5 (the nearest entry of the 1024^2 table is off by up to ~2e-4)
float psi_series(float df, float db) {
    float p = df, q = 0.5 * (db - df);
    float p2 = p * p, q2 = q * q, pq = p * q, p3 = p2 * p, q3 = q2 * q;
    float i1 = p / 2.0 + q / 3.0;
    float i2 = p2 / 3.0 + pq / 2.0 + q2 / 5.0;
    float i3 = p3 / 4.0 + 0.6 * p2 * q + 0.5 * p * q2 + q3 / 7.0;
    float i4 = p2 * p2 / 5.0 + (2.0 / 3.0) * p2 * pq + (6.0 / 7.0) * p2 * q2 + 0.5 * pq * q2 + q2 * q2 / 9.0;
    float i5 = p3 * p2 / 6.0 + (5.0 / 7.0) * p2 * p2 * q + 1.25 * p3 * q2 + (10.0 / 9.0) * p2 * q3
             + 0.5 * p * q2 * q2 + q3 * q2 / 11.0;
    return 1.0 - i1 + i2 / 2.0 - i3 / 6.0 + i4 / 24.0 - i5 / 120.0;
}
