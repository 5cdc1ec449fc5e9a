#version 430
// VF-Ray-GPU with the eye inside the mesh (perspective): every pixel's ray starts at the eye in
// the tetrahedron that contains it (found on the host: eye_tet, the scalar there eye_scalar)
// instead of at a visible face. Here the first cell: its exit face is the one whose cone from
// the eye holds the ray (the three orientation predicates of its edges agree, faces taken in
// outward winding); the segment from the eye to it is a finished run of its own, and the walk
// from that face on joins the ray list for vfray_cast.comp. Later entries of the ray into the
// mesh start at visible faces as usual.
layout(local_size_x = 64) in;
#ifndef PERSPECTIVE
#error "vfray_eye.comp is compiled with PERSPECTIVE (an orthographic eye has no position)"
#endif
#include "vfray_common.glsl"
uniform int eye_tet;
uniform float eye_scalar;

void main() {
    if (global_index() >= uint(image_size.x * band_rows)) return;
    int pixel = band_row0 * image_size.x + int(global_index());
    Pixel px = make_pixel(pixel);
    ivec4 tv = tet_vertices(eye_tet);
    vec4 v[4] = vec4[4](view_vertices[tv.x], view_vertices[tv.y], view_vertices[tv.z],
                        view_vertices[tv.w]);
    bool o01 = orient(v[0].xyz, v[1].xyz, tv.x, tv.y, px.uv);
    bool o02 = orient(v[0].xyz, v[2].xyz, tv.x, tv.z, px.uv);
    bool o03 = orient(v[0].xyz, v[3].xyz, tv.x, tv.w, px.uv);
    bool o12 = orient(v[1].xyz, v[2].xyz, tv.y, tv.z, px.uv);
    bool o13 = orient(v[1].xyz, v[3].xyz, tv.y, tv.w, px.uv);
    bool o23 = orient(v[2].xyz, v[3].xyz, tv.z, tv.w, px.uv);
    // faces in outward winding (fi = (v_i, v_i+1, v_i+2) of a positive tetrahedron winds
    // inward for even fi: reversed); the exit face has its three edge predicates true
    int votes[4] = int[4](int(o02) + int(!o12) + int(!o01),   // f0 -> (v0, v2, v1)
                          int(o12) + int(o23) + int(!o13),    // f1 = (v1, v2, v3)
                          int(!o02) + int(o03) + int(!o23),   // f2 -> (v2, v0, v3)
                          int(!o03) + int(o01) + int(o13));   // f3 = (v3, v0, v1)
    int face = 0;
    for (int k = 1; k < 4; ++k) face = votes[k] > votes[face] ? k : face;
    ivec3 s = ((face & 1) == 0 ? ivec3(face, face + 2, face + 1) : ivec3(face, face + 1, face + 2)) & 3;
    vec4 a = v[s.x], b = v[s.y], c = v[s.z];
    vec3 zp, sp;
    create_face(a, b, c, zp, sp);
    vec2 ts = eval_face(zp, sp, a, b, c, px.uv);
    float t_exit = max(ts.x, 0.0);
    float n1 = tf_size - 1.0, x_eye = clamp(eye_scalar, 0.0, 1.0) * n1, x_exit = clamp(ts.y, 0.0, 1.0) * n1;
    // the eye's own cell between the near and far planes: a finished run of its own
    float t0 = min(t_near, t_exit), t1 = min(t_exit, t_far);
    Walk w;
    w.t = t0;
    set_scalar(w, t_exit > 0.0 ? mix(x_eye, x_exit, t0 / t_exit) : x_eye);
    w.acc = vec4(0.0);
    integrate(w, t_exit > 0.0 ? mix(x_eye, x_exit, t1 / t_exit) : x_exit, max(t1 - t0, 0.0) * px.dir_len);
    int own = push_ray(-1, ivec3(0), ivec3(0), 0.0, eye_scalar, pixel);
    if (own >= 0) ray_rgba[own] = w.acc;
    uint cross_ = con_tet[4 * eye_tet + face];
    int next = int(cross_ & uint(NEIGHBOUR_MASK));
    if (next != eye_tet && w.acc.a < max_opacity && t_exit < t_far)
        push_ray(next, neighbour_slots(cross_, s, face), ivec3(tv[s.x], tv[s.y], tv[s.z]), t_exit, ts.y, pixel);
    atomicAdd(counters[C_EYE], 1u);
    add_cells(1u);
}
