#version 410
// HAPT geometry stage, direct volume rendering (thesis 3.4 "Projection", appendices C and D).
// Classification after the perspective divide with the four cross products of appendix D and
// the Ternary Truth Table TTT_TABLE (derived in core/render/classification.py; near-collinear
// projections snapped to classes 3 / 4, pt_classify.glsl). The thick vertex X is the Radon point
// of the projected vertices (weights = signed minors); its front and back points are found on
// the eye ray with perspective-correct weights and carry (scalar_front, scalar_back, thickness)
// measured in view space; thin vertices carry (s, s, 0). For classes 1, 3, 4 X is the lone vertex
// at the clip position of its thin copies (bit-identical fan edges with the neighbours).
// Every vertex lies on the visible side of the near plane (core/render/near_clip.py splits the
// cells it cuts on the CPU), so gl_Position.z is 0: the GL clipper cuts nothing at the near or
// far plane. With ISO_IN_DVR the flat, head-lit iso-surface colours of this cell are passed on
// so the fragment stage can split the ray integral at the iso-values (mode 'dvr+iso').
layout(points) in;
layout(triangle_strip, max_vertices = 8) out;

uniform mat4 proj;

in Tet {
    vec4 view_s[4];
} tet[];

out vec3 f_segment;  // scalar_front, scalar_back, thickness
// Exact perspective segments: over each fan triangle the front and back surfaces are planes
// through (X_front | X_back, a, b); the front is interpolated perspective-correctly (gl_Position
// is the front point). On the back plane q = w_front / w_back and scalar_back * q are affine in
// the front point, so they are perspective-correct attributes too: the fragment gets
// w_back / w_front = 1 / q exactly. (noperspective attributes would do the same in exact
// arithmetic, but Mesa's clipper interpolates them wrongly where it clips a triangle at the
// view's sides: NaN wedges at the image corners.)
#ifdef PERSPECTIVE
out vec3 f_front;  // view-space front point
out vec2 f_back;   // (scalar_back, 1) * w_front / w_back
#endif
#ifdef ISO_IN_DVR
uniform float iso_value[N_ISO];  // normalised, ascending
uniform vec4 iso_rgba[4];
uniform vec4 lighting;  // ambient, diffuse, specular, shininess
flat out vec4 f_iso_colour[N_ISO];  // premultiplied, shaded; N_ISO: compile-time count
vec4 cell_iso[N_ISO];  // this cell's, written with every vertex (outputs are undefined after EmitVertex)
#endif

#include "pt_classify.glsl"

void put(vec4 pos, vec3 seg, vec3 front, float w_ratio) {
    gl_Position = vec4(pos.xy, 0.0, pos.w);
    f_segment = seg;
#ifdef ISO_IN_DVR
    for (int k = 0; k < N_ISO; ++k) f_iso_colour[k] = cell_iso[k];
#endif
#ifdef PERSPECTIVE
    f_front = front;
    f_back = vec2(seg.y, 1.0) * w_ratio;
#endif
    EmitVertex();
}

#ifdef ISO_IN_DVR
#include "hapt_lighting.glsl"
#endif

void main() {
    vec4 c[4];
    vec3 v[4];
    float s[4];
    vec2 p[4];
    for (int i = 0; i < 4; ++i) {
        v[i] = tet[0].view_s[i].xyz;
        s[i] = tet[0].view_s[i].w;
        c[i] = proj * vec4(v[i], 1.0);
#ifdef PERSPECTIVE
        if (c[i].w <= 0.0) return;  // behind the eye (the CPU split leaves none)
        p[i] = c[i].xy / c[i].w;
#else
        p[i] = c[i].xy;  // orthographic: w = 1
#endif
    }
    vec4 tests = projection_tests(p);
    int code = ttt_code(tests);
    int cls = code & 15;
    if (cls == 0) return;
    int q0 = (code >> 4) & 3, q1 = (code >> 6) & 3, q2 = (code >> 8) & 3, q3 = (code >> 10) & 3;

    // Radon weights lambda = (D0, -D1, D2, -D3); perspective-correct on each side.
    float lam[4] = float[4](tests.w, -tests.z, tests.y, -tests.x);
    vec3 pa = vec3(0.0), pb = vec3(0.0);
    float sa = 0.0, sb = 0.0, wa = 0.0, wb = 0.0;
    for (int i = 0; i < 4; ++i) {
#ifdef PERSPECTIVE
        float a = max(lam[i], 0.0) / c[i].w;
        float b = max(-lam[i], 0.0) / c[i].w;
#else
        float a = max(lam[i], 0.0);
        float b = max(-lam[i], 0.0);
#endif
        pa += a * v[i]; sa += a * s[i]; wa += a;
        pb += b * v[i]; sb += b * s[i]; wb += b;
    }
    pa /= wa; sa /= wa; pb /= wb; sb /= wb;
    bool a_front = pa.z >= pb.z;
    vec3 front = a_front ? pa : pb;
    vec3 thick = vec3(a_front ? sa : sb, a_front ? sb : sa, distance(pa, pb));
    vec3 back = a_front ? pb : pa;
    vec4 X = proj * vec4(front, 1.0);
    float X_ratio = X.w / (proj * vec4(back, 1.0)).w;  // w_front / w_back
    if (cls != 2) {  // X is the lone vertex q0: its own clip position (scaled to the front's w)
#ifdef PERSPECTIVE
        X = c[q0] * (X.w / c[q0].w);
#else
        X = c[q0];
#endif
    }

#ifdef ISO_IN_DVR
    // shade only cells that some iso-value crosses (the others' fragments never read them)
    float smin = min(min(s[0], s[1]), min(s[2], s[3])), smax = max(max(s[0], s[1]), max(s[2], s[3]));
    bool crossed = false;
    for (int k = 0; k < N_ISO; ++k) crossed = crossed || (iso_value[k] > smin && iso_value[k] < smax);
    vec4 colours[4] = vec4[4](vec4(0.0), vec4(0.0), vec4(0.0), vec4(0.0));
    if (crossed) iso_colours(v, s, colours);
    for (int k = 0; k < N_ISO; ++k) cell_iso[k] = colours[k];
#endif

#define PUT(q) put(c[q], vec3(s[q], s[q], 0.0), v[q], 1.0)
#define PUTX put(X, thick, front, X_ratio)
    if (cls == 1) {         // (t; a, b, c): strip a b X c a
        PUT(q1); PUT(q2); PUTX; PUT(q3); PUT(q1);
    } else if (cls == 2) {  // edges ab x cd: strip a c X b d, then X d a
        PUT(q0); PUT(q2); PUTX; PUT(q1); PUT(q3);
        EndPrimitive();
        PUTX; PUT(q3); PUT(q0);
    } else if (cls == 3) {  // t on edge uw, z off: strip u z X w
        PUT(q1); PUT(q3); PUTX; PUT(q2);
    } else {                // t over t2: triangle X z1 z2
        PUTX; PUT(q2); PUT(q3);
    }
    EndPrimitive();
}
