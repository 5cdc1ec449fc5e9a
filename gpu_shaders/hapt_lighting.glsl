// Flat head-light shading of the iso-surfaces of one tetrahedron (thesis 3.4 "Iso-surfaces
// Rendering"): the face normal is the gradient of the linear scalar field in the cell.
vec3 cell_gradient(vec3 v[4], float s[4]) {
    mat3 m = transpose(mat3(v[1] - v[0], v[2] - v[0], v[3] - v[0]));
    vec3 ds = vec3(s[1] - s[0], s[2] - s[0], s[3] - s[0]);
    return inverse(m) * ds;
}

vec4 shade_iso(vec3 normal, vec3 to_eye, vec4 rgba) {
    float d = abs(dot(normal, to_eye));  // two-sided
    vec3 colour = rgba.rgb * (lighting.x + lighting.y * d) + vec3(lighting.z * pow(d, lighting.w));
    return vec4(min(colour, vec3(1.0)) * rgba.a, rgba.a);
}

void iso_colours(vec3 v[4], float s[4], out vec4 colours[4]) {
    vec3 g = cell_gradient(v, s);
    float gl = length(g);
    vec3 n = gl > 0.0 ? g / gl : vec3(0.0, 0.0, 1.0);
    vec3 centre = 0.25 * (v[0] + v[1] + v[2] + v[3]);
    vec3 to_eye = proj[3][3] > 0.5 ? vec3(0.0, 0.0, 1.0) : normalize(-centre);
    for (int k = 0; k < 4; ++k) colours[k] = shade_iso(n, to_eye, iso_rgba[k]);
}
