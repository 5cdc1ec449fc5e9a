#version 410
// HAPT geometry stage, orthographic direct volume rendering by silhouette: one point per sorted
// cell in, the one triangle covering its projection out (hapt_silhouette.glsl says which
// triangle and what its corners carry; hapt.frag, SILHOUETTE, takes each pixel's segment from
// the face planes). The vertex-stage twin, hapt_silhouette.vert, draws the same triangles
// without a geometry stage.
layout(points) in;
layout(triangle_strip, max_vertices = 3) out;

uniform mat4 proj;

in Tet {
    vec4 view_s[4];
} tet[];

out vec4 f_planes;     // view depth of each face plane (face i opposite vertex i), minus z0
out float f_scalar0;   // the scalar where this pixel's ray is at depth z0
flat out vec4 f_side;  // +1: front-facing face, -1: back-facing, 0: edge-on
flat out float f_gz;   // d scalar / d depth

#include "pt_classify.glsl"
#include "hapt_silhouette.glsl"

void main() {
    vec3 v[4];
    float s[4];
    for (int i = 0; i < 4; ++i) {
        v[i] = tet[0].view_s[i].xyz;
        s[i] = tet[0].view_s[i].w;
    }
    if (!silhouette_setup(v, s)) return;
    for (int k = 0; k < 3; ++k) {
        silhouette_corner(k, gl_Position, f_planes, f_scalar0);
        f_side = sil_side;
        f_gz = sil_gz;
        EmitVertex();
    }
    EndPrimitive();
}
