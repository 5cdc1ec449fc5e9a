// One cell's silhouette triangle (orthographic DVR; thesis 3.4 "Projection", the classification
// of appendix D as in pt_classify.glsl), shared by the geometry stage (hapt_silhouette.geom: one
// point per cell in, the triangle out) and the vertex stage (hapt_silhouette.vert: three
// vertices per cell, each one computing the cell and taking its own corner).
// Instead of the 3-4 triangles of the thick-vertex fan, ONE triangle covering the cell's
// projection: its silhouette for classes 1, 3, 4; for class 2 (a quad a c b d, the diagonals ab
// and cd crossing at X) the triangle with apex at the vertex farthest from X (by the Radon
// weights, relative to its diagonal), its sides along the apex's two quad edges and its base
// through the opposite vertex, parallel to the other diagonal: at most twice the quad's area.
// The fragments outside the cell's projection find no segment (front above back: the ray misses
// the cell) and are discarded (hapt.frag). In an orthographic view every face plane's view depth
// and the linear scalar along a pixel's ray are affine in screen space, so each corner carries
// the depths of the four face planes (relative to vertex 0's depth) and the scalar at that
// reference depth; the fragment stage (hapt.frag, SILHOUETTE) takes the front point on the
// nearest-to-the-back of the front-facing planes and the back point on the nearest-to-the-front
// of the back-facing ones: the same segment (scalar_front, scalar_back, thickness) as the fan
// interpolates, exactly. Faces whose projection the classification snapped to a line
// (COLLINEAR_PX: a zero test) are edge-on and bound nothing. Cells of (near) zero volume are
// dropped (their segments have no length). Orthographic only: in perspective the plane depths
// are not affine in screen space (hapt_dvr.geom serves perspective and 'dvr+iso').
// Needs: pt_classify.glsl included before, the uniform proj.

vec4 sil_c[4];    // clip-space vertices
float sil_z[4];   // view depths minus z0
float sil_s0[4];  // each vertex's scalar moved along the ray to depth z0
vec4 sil_ext;     // each face plane's depth at its opposite vertex
vec4 sil_side;    // +1: front-facing face, -1: back-facing, 0: edge-on
float sil_gz;     // d scalar / d depth
// corner k of the triangle: the point at parameter sil_t[k] on the line from vertex
// sil_from[k] towards vertex sil_to[k] (t = 0: the vertex itself)
ivec3 sil_from, sil_to;
vec3 sil_t;

// the cell (view-space vertices v, scalars s) classified and its triangle set up; false: it
// draws nothing (projection degenerate, or no volume)
bool silhouette_setup(vec3 v[4], float s[4]) {
    vec2 p[4];
    for (int i = 0; i < 4; ++i) {
        sil_c[i] = proj * vec4(v[i], 1.0);
        p[i] = sil_c[i].xy;  // orthographic: w = 1
    }
    vec4 tests = projection_tests(p);
    int code = ttt_code(tests);
    int cls = code & 15;
    if (cls == 0) return false;
    int q0 = (code >> 4) & 3, q1 = (code >> 6) & 3, q2 = (code >> 8) & 3, q3 = (code >> 10) & 3;
    // depths relative to vertex 0 (the cell's size, not its distance, sets the rounding)
    vec3 e1 = v[1] - v[0], e2 = v[2] - v[0], e3 = v[3] - v[0];
    vec3 c23 = cross(e2, e3), c31 = cross(e3, e1), c12 = cross(e1, e2);
    float det = dot(e1, c23);  // 6 x signed volume
    if (abs(det) <= 1e-6 * length(e1) * length(e2) * length(e3)) return false;
    // the scalar's gradient: [e1 e2 e3]^T g = (s1 - s0, s2 - s0, s3 - s0)
    vec3 g = ((s[1] - s[0]) * c23 + (s[2] - s[0]) * c31 + (s[3] - s[0]) * c12) / det;
    sil_gz = g.z;
    for (int i = 0; i < 4; ++i) {
        sil_z[i] = v[i].z - v[0].z;
        sil_s0[i] = s[i] - sil_gz * sil_z[i];
    }
    // face i (opposite vertex i): its normal's z and its plane depth above vertex i; test 3 - i
    // of projection_tests is the projected area of face i (zero: snapped edge-on)
    vec4 area = tests.wzyx;
    for (int i = 0; i < 4; ++i) {
        int a = (i + 1) & 3, b = (i + 2) & 3, cc = (i + 3) & 3;
        vec3 n = cross(v[b] - v[a], v[cc] - v[a]);
        if (dot(n, v[i] - v[a]) > 0.0) n = -n;  // outward
        bool edge_on = area[i] == 0.0 || n.z == 0.0;
        sil_side[i] = edge_on ? 0.0 : sign(n.z);
        // the plane through a with normal n at vertex i's (x, y)
        sil_ext[i] = edge_on ? sil_z[i] : sil_z[a] - dot(n.xy, v[i].xy - v[a].xy) / n.z;
    }
    sil_t = vec3(0.0);
    if (cls == 2) {  // edges ab x cd: the quad a c b d, in one triangle
        // X = (w_a a + w_b b) / (w_a + w_b) = (w_c c + w_d d) / (w_c + w_d), w = |Radon weight|;
        // mu = |apex X| / |apex opposite|; scaling by 1 / mu about the apex takes X to the
        // opposite vertex and the other diagonal's line through it
        float lam[4] = float[4](tests.w, -tests.z, tests.y, -tests.x);
        float wa = abs(lam[q0]), wb = abs(lam[q1]), wc = abs(lam[q2]), wd = abs(lam[q3]);
        float mu_a = wb / (wa + wb), mu_c = wd / (wc + wd);
        int apex = q0, u = q2, w = q3;
        float mu = mu_a;
        if (1.0 - mu_a > mu) { apex = q1; mu = 1.0 - mu_a; }
        if (mu_c > mu) { apex = q2; u = q0; w = q1; mu = mu_c; }
        if (1.0 - mu_c > mu) { apex = q3; u = q0; w = q1; mu = 1.0 - mu_c; }
        sil_from = ivec3(apex);
        sil_to = ivec3(apex, u, w);
        sil_t = vec3(0.0, 1.0 / mu, 1.0 / mu);
    } else if (cls == 4) {  // t over t2: the triangle t z1 z2
        sil_from = sil_to = ivec3(q0, q2, q3);
    } else {                // class 1 (t; a, b, c): the triangle a b c; class 3 (t on edge uw,
        sil_from = sil_to = ivec3(q1, q2, q3);  // z off): the triangle u w z
    }
    return true;
}

// corner k's clip position, face-plane depths and scalar at z0: every attribute is affine in
// screen space, so a point between two vertices has the same mix of their values
void silhouette_corner(int k, out vec4 position, out vec4 planes, out float scalar0) {
    int a = sil_from[k], m = sil_to[k];
    float t = sil_t[k];
    vec4 da = vec4(sil_z[a]), dm = vec4(sil_z[m]);
    da[a] = sil_ext[a];
    dm[m] = sil_ext[m];
    position = vec4(mix(sil_c[a].xy, sil_c[m].xy, t), 0.0, 1.0);
    planes = mix(da, dm, t);
    scalar0 = mix(sil_s0[a], sil_s0[m], t);
}
