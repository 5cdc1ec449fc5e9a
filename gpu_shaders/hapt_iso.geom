#version 410
// HAPT geometry stage, iso-surfaces alone (thesis 3.4 "Iso-surfaces Rendering"): marching
// tetrahedra on the fly, one triangle (1 vertex on the other side) or a quad strip (2 and 2)
// per crossed iso-value, flat normal = the cell's scalar gradient, head-light diffuse+specular.
// The iso-values of one cell are emitted far-to-near (the scalar is monotonic along the view
// ray inside a cell), so back-to-front blending stays ordered inside the cell too.
// Surfaces need no CPU near-plane split: the GL clipper cuts them exactly at the near plane,
// also where a cell reaches behind the eye (proj has no far plane: Camera.without_far_plane).
layout(points) in;
#ifndef ISO_MAX_VERTICES
#define ISO_MAX_VERTICES 16
#endif
layout(triangle_strip, max_vertices = ISO_MAX_VERTICES) out;  // 4 per iso-value (set per program)

uniform mat4 proj;
uniform int n_iso;
uniform float iso_value[4];
uniform vec4 iso_rgba[4];
uniform vec4 lighting;  // ambient, diffuse, specular, shininess

in Tet {
    vec4 view_s[4];
} tet[];

flat out vec4 f_colour;

#include "hapt_lighting.glsl"

vec3 v[4];
float s[4];

void put_edge(int i, int j, float value) {
    float d = s[j] - s[i];
    float u = d != 0.0 ? clamp((value - s[i]) / d, 0.0, 1.0) : 0.5;
    gl_Position = proj * vec4(mix(v[i], v[j], u), 1.0);
    EmitVertex();
}

void main() {
    for (int i = 0; i < 4; ++i) {
        v[i] = tet[0].view_s[i].xyz;
        s[i] = tet[0].view_s[i].w;
    }
    vec4 colours[4];
    iso_colours(v, s, colours);
    vec3 g = cell_gradient(v, s);
    vec3 centre = 0.25 * (v[0] + v[1] + v[2] + v[3]);
    vec3 dir = proj[3][3] > 0.5 ? vec3(0.0, 0.0, -1.0) : normalize(centre);
    bool far_is_high = dot(g, dir) > 0.0;  // scalar grows away from the eye
    for (int kk = 0; kk < n_iso; ++kk) {
        int k = far_is_high ? n_iso - 1 - kk : kk;  // iso values are sorted ascending
        float value = iso_value[k];
        int above[4];
        int below[4];
        int na = 0, nb = 0;
        for (int i = 0; i < 4; ++i) {
            if (s[i] >= value) above[na++] = i; else below[nb++] = i;
        }
        if (na == 0 || nb == 0) continue;
        f_colour = colours[k];
        if (na == 1 || nb == 1) {
            int lone = na == 1 ? above[0] : below[0];
            for (int i = 0; i < 4; ++i) if (i != lone) put_edge(lone, i, value);
        } else {  // quad with cycle (a0 b0) (a0 b1) (a1 b1) (a1 b0): strip a0b0 a0b1 a1b0 a1b1
            put_edge(above[0], below[0], value);
            put_edge(above[0], below[1], value);
            put_edge(above[1], below[0], value);
            put_edge(above[1], below[1], value);
        }
        EndPrimitive();
    }
}
