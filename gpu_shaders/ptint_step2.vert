#version 410
// PTINT / IPTINT step 2, vertex stage (thesis 3.3 "Preparing the Arrays for Rendering",
// Fig. 3.11; appendix D): the vertices of the triangle fans. The first N vertices are the mesh's
// (thin vertices: scalar_front = scalar_back = s, thickness 0, both gradients = the vertex
// gradient), then one thick vertex per tetrahedron written from the step-1 targets (its front
// point, (scalar_front, scalar_back, thickness) and, for IPTINT, the front and back gradients).
// PERSPECTIVE: exact segments along each pixel's eye ray as in hapt_dvr.geom -- the front
// surface is interpolated perspective-correctly (gl_Position is the front point), the back
// surface through noperspective (value / w_back, 1 / w_back), the back point lying on the eye
// ray through the front point at distance `thickness` behind it.
uniform mat4 view;
uniform mat4 proj;
in vec4 in_position;  // world xyz (w: the TTT code of a thick vertex, unused here)
in vec4 in_segment;   // scalar_front, scalar_back, thickness (w: centroid depth, unused)
out vec3 f_segment;
#ifdef PERSPECTIVE
out vec3 f_front;               // view-space front point
noperspective out vec2 f_back;  // scalar_back / w_back, 1 / w_back
#endif
#ifdef GRADIENTS
uniform mat3 normal_matrix;     // world -> view for gradients (inverse transpose of the view)
in vec4 in_gradient_front;
in vec4 in_gradient_back;
out vec3 f_gradient_front;
#ifdef PERSPECTIVE
noperspective out vec3 f_gradient_back;  // gradient_back / w_back
#else
out vec3 f_gradient_back;
#endif
#endif

void main() {
    vec4 pv = view * vec4(in_position.xyz, 1.0);
    gl_Position = proj * pv;
    f_segment = in_segment.xyz;
    float inv_w_back = 1.0;
#ifdef PERSPECTIVE
    float r = max(length(pv.xyz), 1e-30);
    vec3 back = pv.xyz * (1.0 + max(in_segment.z, 0.0) / r);
    inv_w_back = 1.0 / (proj * vec4(back, 1.0)).w;
    f_front = pv.xyz;
    f_back = vec2(in_segment.y * inv_w_back, inv_w_back);
#endif
#ifdef GRADIENTS
    f_gradient_front = normal_matrix * in_gradient_front.xyz;
    f_gradient_back = normal_matrix * in_gradient_back.xyz * inv_w_back;
#endif
}
