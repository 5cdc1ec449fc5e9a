#version 410
// PTINT / IPTINT step 1 (thesis 3.3, appendix D): one full-screen triangle over the step-1
// target, whose texels are the tetrahedra (texel (x, y) <-> tetrahedron y * width + x), so the
// fragment stage runs once per tetrahedron. No vertex attributes: the corners come from
// gl_VertexID.
void main() {
    vec2 corner = vec2(float((gl_VertexID & 1) << 2) - 1.0, float((gl_VertexID & 2) << 1) - 1.0);
    gl_Position = vec4(corner, 0.0, 1.0);
}
