#version 410
// PTINT / IPTINT step 2, vertex stage (thesis 3.3 "Preparing the Arrays for Rendering",
// Fig. 3.11; appendix D): the vertices of the triangle fans. The first N vertices are the mesh's
// (thin vertices: scalar_front = scalar_back = s, thickness 0, both gradients = the vertex
// gradient), then one thick vertex per tetrahedron written from the step-1 targets (its front
// point, (scalar_front, scalar_back, thickness) and, for IPTINT, the front and back gradients).
// PERSPECTIVE: exact segments along each pixel's eye ray as in hapt_dvr.geom -- the front
// surface is interpolated perspective-correctly (gl_Position is the front point); on the back
// surface q = w_front / w_back and (scalar_back, gradient_back) * q are perspective-correct
// attributes too, the back point lying on the eye ray through the front point at distance
// `thickness` behind it. A thick vertex stored at its lone vertex as the segment's back end
// (code >= 4096, ptint_step1.frag) keeps that vertex's clip position (scaled to the front's w).
// Every vertex lies on the visible side of the near plane (core/render/near_clip.py), so
// gl_Position.z is 0: the GL clipper cuts nothing at the near or far plane.
uniform mat4 view;
uniform mat4 proj;
in vec4 in_position;  // world xyz; w: the TTT code of a thick vertex (0 for thin vertices)
in vec4 in_segment;   // scalar_front, scalar_back, thickness (w: centroid depth, unused)
out vec3 f_segment;
#ifdef PERSPECTIVE
out vec3 f_front;  // view-space front point
out vec2 f_back;   // (scalar_back, 1) * w_front / w_back
#endif
#ifdef GRADIENTS
uniform mat3 normal_matrix;     // world -> view for gradients (inverse transpose of the view)
in vec4 in_gradient_front;
in vec4 in_gradient_back;
out vec3 f_gradient_front;
out vec3 f_gradient_back;      // gradient_back * w_front / w_back
#endif

void main() {
    vec4 pv = view * vec4(in_position.xyz, 1.0);
    vec4 clip = proj * pv;
    vec3 front = pv.xyz;
    float l = max(in_segment.z, 0.0);
    float ratio = 1.0;
    bool lone_back = in_position.w >= 4096.0;
#ifdef PERSPECTIVE
    if (lone_back) {
        front = pv.xyz * (1.0 - l / max(length(pv.xyz), 1e-30));
        clip *= (proj * vec4(front, 1.0)).w / clip.w;
    }
    vec3 back = front * (1.0 + l / max(length(front), 1e-30));
    ratio = clip.w / (proj * vec4(back, 1.0)).w;
    f_front = front;
    f_back = vec2(in_segment.y, 1.0) * ratio;
#endif
    gl_Position = vec4(clip.xy, 0.0, clip.w);
    f_segment = in_segment.xyz;
#ifdef GRADIENTS
    f_gradient_front = normal_matrix * in_gradient_front.xyz;
    f_gradient_back = normal_matrix * in_gradient_back.xyz * ratio;
#endif
}
