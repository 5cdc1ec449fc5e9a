#version 430
// VF-Ray-GPU, first kernel (thesis 3.1, "First Kernel"): one invocation per external face
// (extFaces). Face creation starts with the z plane; the face is visible when the fourth
// vertex of its tetrahedron lies behind it (orthographic: the thesis's test, the z of the fourth
// vertex against the z of its projection on the face; perspective: the equivalent back-face
// test against the eye, which also holds for vertices behind the eye). Only visible faces get
// their scalar plane and are written to visFaces.
layout(local_size_x = 64) in;
#include "vfray_common.glsl"
uniform uint n_ext_faces;

void main() {
    uint i = global_index();
    if (i >= n_ext_faces) return;
    int face_id = ext_faces[i];
    int tet = face_id >> 2, f = face_id & 3;
    ivec4 tv = tet_vertices(tet);
    vec4 a = view_vertices[tv[f]];
    vec4 b = view_vertices[tv[(f + 1) & 3]];
    vec4 c = view_vertices[tv[(f + 2) & 3]];
    vec4 fourth = view_vertices[tv[(f + 3) & 3]];
    vec3 zp, sp;
#ifdef PERSPECTIVE
    vec3 n = cross(b.xyz - a.xyz, c.xyz - a.xyz);
    if (dot(n, fourth.xyz - a.xyz) > 0.0) n = -n;  // outward
    if (!(dot(n, a.xyz) < 0.0)) return;             // the eye (origin) is on its outer side
#else
    vec3 n = cross(b.xyz - a.xyz, c.xyz - a.xyz);
    float inz = 1.0 / n.z;
    vec2 slope = n.xy * inz;
    float t0 = -a.z - slope.x * a.x - slope.y * a.y;
    float t_face = slope.x * fourth.x + slope.y * fourth.y + t0;  // depth of the projection
    if (!(t_face < -fourth.z)) return;  // the fourth vertex is not behind the face
#endif
    create_face(a, b, c, zp, sp);
    uint k = atomicAdd(counters[C_VISIBLE], 1u);
    vis_faces[k] = VisFace(vec4(zp, intBitsToFloat(face_id)), vec4(sp, 0.0));
}
