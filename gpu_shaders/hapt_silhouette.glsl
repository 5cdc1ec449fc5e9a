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

vec4 sil_cx, sil_cy;  // the four vertices' clip x and y (orthographic: w = 1)
vec4 sil_z;           // view depths minus z0 (sil_z.x = 0)
vec4 sil_s0;          // each vertex's scalar moved along the ray to depth z0
vec4 sil_ext;         // each face plane's depth at its opposite vertex
vec4 sil_side;        // +1: front-facing face, -1: back-facing, 0: edge-on
float sil_gz;         // d scalar / d depth
// corner k of the triangle as weights over the four vertices (sil_w[k]: a vertex, or a point
// on the line from one vertex towards another); every attribute is affine in screen space, so
// the corner's attribute is the same weighting of the vertices'. Straight-line code: no local
// array is indexed by a per-invocation value (llvmpipe runs such an index lane by lane through
// memory), the vertices are picked by one-hot weight vectors.
vec4 sil_w0, sil_w1, sil_w2;

vec4 one_hot(int i) { return vec4(equal(ivec4(0, 1, 2, 3), ivec4(i))); }

// the cell (view-space vertices v, scalars s) classified and its triangle set up; false: it
// draws nothing (projection degenerate, or no volume)
bool silhouette_setup(vec3 v[4], float s[4]) {
    vec2 p[4];
    for (int i = 0; i < 4; ++i) {
        p[i] = (proj * vec4(v[i], 1.0)).xy;  // orthographic: w = 1
    }
    sil_cx = vec4(p[0].x, p[1].x, p[2].x, p[3].x);
    sil_cy = vec4(p[0].y, p[1].y, p[2].y, p[3].y);
    vec4 tests = projection_tests(p);
    int code = ttt_code(tests);
    int cls = code & 15;
    if (cls == 0) return false;
    int q0 = (code >> 4) & 3, q1 = (code >> 6) & 3, q2 = (code >> 8) & 3, q3 = (code >> 10) & 3;
    // depths relative to vertex 0 (the cell's size, not its distance, sets the rounding)
    vec3 e1 = v[1] - v[0], e2 = v[2] - v[0], e3 = v[3] - v[0];
    vec3 c23 = cross(e2, e3);
    float det = dot(e1, c23);  // 6 x signed volume
    if (abs(det) <= 1e-6 * length(e1) * length(e2) * length(e3)) return false;
    // the barycentric coordinates' depth slopes d lambda_i / d z: grad lambda_i = c_i / det for
    // i = 1, 2, 3 (c_1 = e2 x e3, c_2 = e3 x e1, c_3 = e1 x e2), grad lambda_0 = -(their sum)
    vec3 cz = vec3(c23.z, e3.x * e1.y - e3.y * e1.x, e1.x * e2.y - e1.y * e2.x);
    vec4 slope = vec4(-(cz.x + cz.y + cz.z), cz) / det;
    // the scalar's gradient sum_i s_i grad lambda_i; only its depth component is needed
    sil_gz = dot(vec4(s[0], s[1], s[2], s[3]), slope);
    sil_z = vec4(0.0, e1.z, e2.z, e3.z);
    sil_s0 = vec4(s[0], s[1], s[2], s[3]) - sil_gz * sil_z;
    // face i (opposite vertex i) is the plane lambda_i = 0 and its outward normal is
    // -grad lambda_i: it faces the viewer (+1) where lambda_i falls towards the viewer (+z), and
    // on vertex i's ray it lies where lambda_i has dropped from 1 to 0, at depth
    // z_i - 1 / slope_i. Test 3 - i of projection_tests is the projected area of face i (zero:
    // snapped edge-on); an edge-on face bounds nothing.
    vec4 area = tests.wzyx;
    for (int i = 0; i < 4; ++i) {
        bool edge_on = area[i] == 0.0 || slope[i] == 0.0;
        sil_side[i] = edge_on ? 0.0 : -sign(slope[i]);
        sil_ext[i] = edge_on ? sil_z[i] : sil_z[i] - 1.0 / slope[i];
    }
    if (cls == 2) {  // edges ab x cd: the quad a c b d, in one triangle
        // X = (w_a a + w_b b) / (w_a + w_b) = (w_c c + w_d d) / (w_c + w_d), w = |Radon weight|;
        // mu = |apex X| / |apex opposite|; scaling by 1 / mu about the apex takes X to the
        // opposite vertex and the other diagonal's line through it
        vec4 lam = abs(vec4(tests.w, -tests.z, tests.y, -tests.x));
        float wa = dot(lam, one_hot(q0)), wb = dot(lam, one_hot(q1));
        float wc = dot(lam, one_hot(q2)), wd = dot(lam, one_hot(q3));
        float mu_a = wb / (wa + wb), mu_c = wd / (wc + wd);
        int apex = q0, u = q2, w = q3;
        float mu = mu_a;
        if (1.0 - mu_a > mu) { apex = q1; mu = 1.0 - mu_a; }
        if (mu_c > mu) { apex = q2; u = q0; w = q1; mu = mu_c; }
        if (1.0 - mu_c > mu) { apex = q3; u = q0; w = q1; mu = 1.0 - mu_c; }
        float t = 1.0 / mu;
        sil_w0 = one_hot(apex);
        sil_w1 = (1.0 - t) * sil_w0 + t * one_hot(u);
        sil_w2 = (1.0 - t) * sil_w0 + t * one_hot(w);
    } else if (cls == 4) {  // t over t2: the triangle t z1 z2
        sil_w0 = one_hot(q0);
        sil_w1 = one_hot(q2);
        sil_w2 = one_hot(q3);
    } else {                // class 1 (t; a, b, c): the triangle a b c; class 3 (t on edge uw,
        sil_w0 = one_hot(q1);  // z off): the triangle u w z
        sil_w1 = one_hot(q2);
        sil_w2 = one_hot(q3);
    }
    return true;
}

// corner k's clip position, face-plane depths and scalar at z0: the weighting sil_w[k] of the
// vertices' values; at vertex i the four plane depths are its own depth, except face i's plane,
// whose depth there is sil_ext[i]
void silhouette_corner(int k, out vec4 position, out vec4 planes, out float scalar0) {
    vec4 w = k == 0 ? sil_w0 : (k == 1 ? sil_w1 : sil_w2);
    position = vec4(dot(w, sil_cx), dot(w, sil_cy), 0.0, 1.0);
    planes = w.x * vec4(sil_ext.x, sil_z.xxx) + w.y * vec4(sil_z.y, sil_ext.y, sil_z.yy)
           + w.z * vec4(sil_z.zz, sil_ext.z, sil_z.z) + w.w * vec4(sil_z.www, sil_ext.w);
    scalar0 = dot(w, sil_s0);
}
