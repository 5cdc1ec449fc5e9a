#version 410
// PTINT / IPTINT step 1 (thesis 3.3 "Gradient Information", Fig. 3.9-3.10; appendix D): one
// fragment per tetrahedron. The mesh lives on the GPU as float textures: the Tetrahedra Texture
// (RGBA32I, the four vertex indices of one tetrahedron per texel, laid out like this target),
// the Vertices Texture (RGBA32F: x, y, z, normalised scalar) and, for IPTINT (GRADIENTS), the
// Gradients Texture (RGBA32F: per-vertex gradient). Outputs, into multiple render targets:
//   0: the thick vertex and the packed Ternary Truth Table entry (class | perm << 4 .. of
//      core/render/classification.py) as a float: for class 2 the thick vertex's front point
//      (world space); for classes 1, 3, 4 the lone vertex perm0 itself, bit-identical to its thin
//      copy (watertight fan edges), with 4096 added to the code when it is the segment's back
//      end (ptint_step2.vert then finds the front point on its eye ray);
//   1: (scalar_front, scalar_back, thickness, centroid depth);
//   2, 3 (GRADIENTS): front and back gradients at the thick vertex.
// Classification after the perspective divide with the four cross products of appendix D
// (near-collinear projections snapped, pt_classify.glsl); the
// thick vertex is the Radon point of the projected vertices, its front and back points on the
// eye ray found with perspective-correct weights (the same construction as hapt_dvr.geom), so
// the thickness is measured along the eye ray in view space. Centroid depth as Camera.depth:
// -z_view (orthographic) or the eye distance (PERSPECTIVE). A tetrahedron with a vertex behind
// the eye gets code 0 (the CPU draws the visible pieces of the cells the near plane cuts).
uniform isampler2D tets_texture;
uniform sampler2D vertices_texture;
#ifdef GRADIENTS
uniform sampler2D gradients_texture;
#endif
uniform mat4 view;
uniform mat4 proj;
uniform int n_tets;
uniform int tets_width;
uniform int vertices_width;

layout(location = 0) out vec4 out_thick;
layout(location = 1) out vec4 out_segment;
#ifdef GRADIENTS
layout(location = 2) out vec4 out_gradient_front;
layout(location = 3) out vec4 out_gradient_back;
#endif

#include "pt_classify.glsl"

ivec2 texel(int i, int width) { return ivec2(i % width, i / width); }

void main() {
    ivec2 xy = ivec2(gl_FragCoord.xy);
    int id = xy.y * tets_width + xy.x;
    out_thick = vec4(0.0);
    out_segment = vec4(0.0);
#ifdef GRADIENTS
    out_gradient_front = vec4(0.0);
    out_gradient_back = vec4(0.0);
#endif
    if (id >= n_tets) return;
    ivec4 ids = texelFetch(tets_texture, xy, 0);
    vec3 P[4];   // world
    vec3 v[4];   // view
    vec4 c[4];   // clip
    vec2 p[4];   // after the divide
    float s[4];
#ifdef GRADIENTS
    vec3 g[4];
#endif
    bool behind = false;
    for (int i = 0; i < 4; ++i) {
        vec4 ps = texelFetch(vertices_texture, texel(ids[i], vertices_width), 0);
        P[i] = ps.xyz;
        s[i] = ps.w;
#ifdef GRADIENTS
        g[i] = texelFetch(gradients_texture, texel(ids[i], vertices_width), 0).xyz;
#endif
        vec4 pv = view * vec4(P[i], 1.0);
        v[i] = pv.xyz;
        c[i] = proj * pv;
        behind = behind || c[i].w <= 0.0;
        p[i] = c[i].xy / c[i].w;
    }
    vec3 centre = 0.25 * (v[0] + v[1] + v[2] + v[3]);
#ifdef PERSPECTIVE
    float depth = length(centre);
#else
    float depth = -centre.z;
#endif
    out_segment = vec4(s[0], s[0], 0.0, depth);
    out_thick = vec4(P[0], 0.0);
    if (behind) return;

    vec4 tests = projection_tests(p);
    int code = ttt_code(tests);
    if ((code & 15) == 0) return;

    // Radon weights lambda = (D0, -D1, D2, -D3), perspective-correct on each side
    float lam[4] = float[4](tests.w, -tests.z, tests.y, -tests.x);
    vec3 va = vec3(0.0), vb = vec3(0.0), Pa = vec3(0.0), Pb = vec3(0.0);
    float sa = 0.0, sb = 0.0, wa = 0.0, wb = 0.0;
#ifdef GRADIENTS
    vec3 ga = vec3(0.0), gb = vec3(0.0);
#endif
    for (int i = 0; i < 4; ++i) {
        float a = max(lam[i], 0.0) / c[i].w;
        float b = max(-lam[i], 0.0) / c[i].w;
        va += a * v[i]; Pa += a * P[i]; sa += a * s[i]; wa += a;
        vb += b * v[i]; Pb += b * P[i]; sb += b * s[i]; wb += b;
#ifdef GRADIENTS
        ga += a * g[i]; gb += b * g[i];
#endif
    }
    va /= wa; Pa /= wa; sa /= wa;
    vb /= wb; Pb /= wb; sb /= wb;
    bool a_front = va.z >= vb.z;
    out_thick = vec4(a_front ? Pa : Pb, float(code));
    int lone = (code >> 4) & 3;
    if ((code & 15) != 2) out_thick = vec4(P[lone], float(code + ((lam[lone] > 0.0) != a_front ? 4096 : 0)));
    out_segment = vec4(a_front ? sa : sb, a_front ? sb : sa, distance(va, vb), depth);
#ifdef GRADIENTS
    ga /= wa; gb /= wb;
    out_gradient_front = vec4(a_front ? ga : gb, 0.0);
    out_gradient_back = vec4(a_front ? gb : ga, 0.0);
#endif
}
