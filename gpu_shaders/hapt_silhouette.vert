#version 410
// HAPT without a geometry stage, orthographic direct volume rendering by silhouette: three
// vertices per sorted cell (glDrawElements(GL_TRIANGLES) over the indices 3 c, 3 c + 1, 3 c + 2
// of each cell c in draw order, so gl_VertexID = 3 c + corner). Every one of the three fetches
// the cell's four vertices from textures, classifies it, sets up its one covering triangle
// (hapt_silhouette.glsl, the same code as hapt_silhouette.geom) and writes its own corner; the
// per-cell values are flat. A cell that draws nothing gets three coincident corners (a
// zero-area triangle, dropped by the rasteriser's setup). GL 4.1 (textures and texelFetch
// only): llvmpipe's geometry stage runs one primitive at a time through its output buffer,
// its vertex stage vectorised over vertices (docs/benchmarks.md, "Making HAPT faster").
uniform mat4 view;
uniform mat4 proj;
uniform sampler2D vertex_texture;  // RGBA32F per vertex: position xyz, normalised scalar w
uniform isampler2D cell_texture;   // RGBA32I per cell: its four vertex indices

out vec4 f_planes;     // view depth of each face plane (face i opposite vertex i), minus z0
out float f_scalar0;   // the scalar where this pixel's ray is at depth z0
flat out vec4 f_side;  // +1: front-facing face, -1: back-facing, 0: edge-on
flat out float f_gz;   // d scalar / d depth

#include "pt_classify.glsl"
#include "hapt_silhouette.glsl"

// texel i of a texture TEXTURE_WIDTH (a power of two, 1 << TEXTURE_WIDTH_LOG2) texels wide
ivec2 texel(int i) { return ivec2(i & ((1 << TEXTURE_WIDTH_LOG2) - 1), i >> TEXTURE_WIDTH_LOG2); }

void main() {
    int cell = gl_VertexID / 3;
    int corner = gl_VertexID - 3 * cell;
    ivec4 ids = texelFetch(cell_texture, texel(cell), 0);
    vec3 v[4];
    float s[4];
    for (int i = 0; i < 4; ++i) {
        vec4 p = texelFetch(vertex_texture, texel(ids[i]), 0);
        v[i] = (view * vec4(p.xyz, 1.0)).xyz;
        s[i] = p.w;
    }
    if (!silhouette_setup(v, s)) {
        gl_Position = vec4(0.0, 0.0, 0.0, 1.0);
        f_planes = vec4(0.0);
        f_scalar0 = 0.0;
        f_side = vec4(0.0);
        f_gz = 0.0;
        return;
    }
    silhouette_corner(corner, gl_Position, f_planes, f_scalar0);
    f_side = sil_side;
    f_gz = sil_gz;
}
