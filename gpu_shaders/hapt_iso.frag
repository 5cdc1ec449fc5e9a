#version 410
// HAPT iso-surface fragments: the flat, head-lit, premultiplied colour of the triangle.
flat in vec4 f_colour;
out vec4 frag_colour;
void main() { frag_colour = f_colour; }
