#ifndef SGB_LIB_SG_SPECULAR_GLSL
#define SGB_LIB_SG_SPECULAR_GLSL
// The glTF GGX specular lobe as SGs (METHOD.md 5; the formulas in sg_direct.comp's header), shared
// by sg-direct, the indirect gather's lobe sampling and its re-evaluation of glossy hits. Needs
// shared/sg.h and lib/gltf_brdf.glsl.

// The GGX NDF of roughness alpha as an SG around the normal: sharpness 2 / alpha^2 and the
// amplitude that gives it unit projected area over the hemisphere, as the GGX NDF's is:
// 2 pi mu (1/l - (1 - e^-l)/l^2) = 1. (The peak-matched 1 / (pi alpha^2) keeps only 57% of the
// energy at alpha = 1 and 93% at alpha = 0.36; the two agree as alpha -> 0.)
vec2 sg_ndf_lobe(float alpha) {
  float l = sg_clamp_sharpness(2.0 / (alpha * alpha));
  return vec2(l, l * l / (6.2831853 * (l + sg_expm1(-l))));
}

// The NDF's SG warped to the incident domain for the view direction v: axis reflect(-v, n),
// sharpness / (4 |n.v|).
struct SgWarpedNdf {
  vec3 axis;
  float sharpness;
};
SgWarpedNdf sg_warp_ndf(vec3 n, vec3 v, float n_dot_v, float ndf_sharpness) {
  return SgWarpedNdf(sg_safe_normalize(2.0 * dot(v, n) * n - v, n), sg_clamp_sharpness(ndf_sharpness / (4.0 * n_dot_v)));
}

// Light lobe (axis p, sharpness lambda, radiance a)'s specular light toward v before its
// visibility: a F(v.h) Vis(n.l, n.v) (n.l) mu <warped NDF, G>, with F, Vis and n.l taken at the
// product lobe's axis l, h = normalize(v + l); 0 where l is below the horizon. product_sharpness:
// the product's, for its visible part.
vec3 sg_specular_lobe(vec3 n, vec3 v, float n_dot_v, vec3 f0, float alpha, float ndf_amplitude, SgWarpedNdf w, vec3 p,
                      float lambda, vec3 a, out float product_sharpness) {
  SgProduct sp = sg_product(w.axis, w.sharpness, p, lambda);
  product_sharpness = sp.sharpness;
  float n_dot_l = dot(n, sp.axis);
  if (n_dot_l <= 0.0) return vec3(0.0);
  vec3 h = sg_safe_normalize(v + sp.axis, n);
  return a * schlick(f0, clamp(dot(v, h), 0.0, 1.0)) *
         (smith_visibility(n_dot_l, n_dot_v, alpha) * n_dot_l * ndf_amplitude * sg_product_integral(sp));
}

#endif
