// Projected-tetrahedra classification, shared by hapt_dvr.geom and ptint_step1.frag (thesis
// appendix D; the CPU twin and the derivation are in core/render/classification.py).
// The four cross-product tests of the projected vertices are taken in pixels^2; a test whose
// triangle is thinner than COLLINEAR_PX pixels (|D| / longest edge) and whose Radon weight moves
// the thick vertex by less than that (|D| * reach / weight sum) counts as zero: a vertex that
// close to the line of two others lies on it (class 3), two that close coincide (class 4).
// Otherwise the rasteriser's sub-pixel snapping can move the thick vertex across a silhouette
// edge and fold the fan over itself (pixels covered twice, thickness extrapolated). The second
// condition keeps the sign of a near-collinear triple in a long needle-like projection, where
// its weight is not negligible.
// Needs: TTT_TABLE, COLLINEAR_PX (defines); the uniform half_viewport = (W/2, H/2).
uniform vec2 half_viewport;

const int TTT[81] = TTT_TABLE;

float cross2(vec2 a, vec2 b) { return a.x * b.y - a.y * b.x; }

// abs(c) <= COLLINEAR_PX * longest and abs(c) * reach <= COLLINEAR_PX * weight_sum, squared
// (no square roots: this runs for every cell)
float snapped_test(float c, float longest2, float reach2, float weight_sum) {
    float e2 = COLLINEAR_PX * COLLINEAR_PX, c2 = c * c;
    return c2 <= e2 * longest2 && c2 * reach2 <= e2 * weight_sum * weight_sum ? 0.0 : c;
}

float dist2(vec2 a, vec2 b) { vec2 d = a - b; return dot(d, d); }

// (test1, test2, test3, test4) of appendix D for projected (NDC) vertices p, near-zeros snapped;
// test k's triangle leaves out vertex 3 - k, whose Radon weight it is
vec4 projection_tests(vec2 p[4]) {
    vec2 q0 = p[0] * half_viewport, q1 = p[1] * half_viewport;
    vec2 q2 = p[2] * half_viewport, q3 = p[3] * half_viewport;
    float e01 = dist2(q0, q1), e02 = dist2(q0, q2), e03 = dist2(q0, q3);  // squared edges
    float e12 = dist2(q1, q2), e13 = dist2(q1, q3), e23 = dist2(q2, q3);
    vec4 c = vec4(cross2(q1 - q0, q2 - q0), cross2(q1 - q0, q3 - q0), cross2(q2 - q0, q3 - q0),
                  cross2(q1 - q2, q1 - q3));
    float sum = 0.5 * (abs(c.x) + abs(c.y) + abs(c.z) + abs(c.w));
    return vec4(snapped_test(c.x, max(max(e01, e02), e12), max(max(e03, e13), e23), sum),
                snapped_test(c.y, max(max(e01, e03), e13), max(max(e02, e12), e23), sum),
                snapped_test(c.z, max(max(e02, e03), e23), max(max(e01, e12), e13), sum),
                snapped_test(c.w, max(max(e12, e13), e23), max(max(e01, e02), e03), sum));
}

// the packed Ternary Truth Table entry: class | perm0 << 4 | perm1 << 6 | perm2 << 8 | perm3 << 10
int ttt_code(vec4 c) {
    ivec4 t = ivec4(sign(c)) + 1;
    return TTT[27 * t.x + 9 * t.y + 3 * t.z + t.w];
}
