// psi from its series (included by rptint.frag and hapt.frag under PSI_SERIES)
// psi = int_0^1 exp(-a(t)) dt, a(t) = p t + q t^2 (p = D_f, q = (D_b - D_f) / 2; D = tau l, the
// optical depths at the two ends), by the Taylor series of exp to the 5th power of a:
// psi ~ sum_n (-1)^n I_n / n!, I_n = int_0^1 a^n dt = sum_k C(n, k) p^k q^(n-k) / (2n - k + 1).
// a rises from 0 to (D_f + D_b) / 2; the renderers (RPTINT, HAPT) compile this in only in the
// frames where every segment has D_f + D_b <= 1 (core/render/common.py PSI_SERIES_MAX), so
// a <= 1/2 and the remainder is below
// a^6 / 6! <= 2.2e-5 (the nearest entry of the 1024^2 table is off by up to ~2e-4).
// The same polynomial in Horner form, sum_j q^j c_j(p) with c_j's coefficients
// (-1)^n C(n, k) / (n! (2n - k + 1)), n = k + j: 20 multiply-adds instead of ~55 operations
float psi_series(float df, float db) {
    float p = df, q = 0.5 * (db - df);
    float c0 = 1.0 + p * (-0.5 + p * (1.0 / 6.0 + p * (-1.0 / 24.0 + p * (1.0 / 120.0 + p * (-1.0 / 720.0)))));
    float c1 = -1.0 / 3.0 + p * (0.25 + p * (-0.1 + p * (1.0 / 36.0 + p * (-1.0 / 168.0))));
    float c2 = 0.1 + p * (-1.0 / 12.0 + p * (1.0 / 28.0 + p * (-1.0 / 96.0)));
    float c3 = -1.0 / 42.0 + p * (1.0 / 48.0 + p * (-1.0 / 108.0));
    float c4 = 1.0 / 216.0 + p * (-1.0 / 240.0);
    return c0 + q * (c1 + q * (c2 + q * (c3 + q * (c4 + q * (-1.0 / 1320.0)))));
}
