// Lit iso-surfaces (included under GRADIENTS by ptint_step2.frag, rptint.frag, rptint_cast.frag):
// the iso-values and their colours, and Phong lighting (thesis 3.3: "the Phong illumination model
// using the interpolated gradient as the surface normal"), two-sided; premultiplied result.
uniform float iso_value[N_ISO];  // normalised, ascending
uniform vec4 iso_rgba[N_ISO];    // straight RGB, alpha = opacity of the surface
uniform vec4 lighting;           // ambient, diffuse, specular, shininess
uniform vec3 light_direction;    // view space, towards the light
uniform int head_light;          // 1: the light is at the eye

vec4 lit_surface(vec3 gradient, vec3 to_eye, vec4 rgba) {
    float len = length(gradient);
    vec3 normal = len > 0.0 ? gradient / len : to_eye;
    if (dot(normal, to_eye) < 0.0) normal = -normal;  // two-sided
    vec3 light = head_light != 0 ? to_eye : light_direction;
    float d = max(dot(normal, light), 0.0);
    float sp = d > 0.0 ? pow(max(dot(reflect(-light, normal), to_eye), 0.0), lighting.w) : 0.0;
    return vec4(min(rgba.rgb * (lighting.x + lighting.y * d) + lighting.z * sp, vec3(1.0)), 1.0) * rgba.a;
}
