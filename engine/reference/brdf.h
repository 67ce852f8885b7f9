#pragma once
// The glTF 2.0 reference BRDF (specification, Appendix B; METHOD.md section 5), evaluated exactly
// in double precision, with importance sampling for the reference path tracer.
//
//   D   GGX, alpha = roughness^2 (clamped below at kMinAlpha: alpha = 0 is a mirror, which a BRDF
//       of finite value cannot represent);
//   V   height-correlated Smith visibility, which contains the 1 / (4 |n.l| |n.v|);
//   F   Schlick, F0 = 0.04, weighted by `specular` (KHR_materials_specular's specularFactor);
//   dielectric = (1 - specular F) baseColor / pi + specular F D V
//   metal      = D V (baseColor + (1 - baseColor)(1 - |v.h|)^5)
//   f          = mix(dielectric, metal, metallic)
//
// Directions are unit vectors pointing away from the surface: wo toward the viewer, wi toward the
// light. The BRDF is zero unless both lie above the shading normal n (reflection only).
#include <glm/glm.hpp>

namespace sgb::reference {

constexpr double kMinAlpha = 1e-3;

struct BrdfParams {
  glm::dvec3 base_color{0.8};
  double metallic = 0.0;
  double roughness = 1.0;
  double specular = 1.0;  // scales F (0: Lambert only)
};

// f(wo, wi) without the cosine factor.
glm::dvec3 brdf_eval(const BrdfParams& m, const glm::dvec3& n, const glm::dvec3& wo, const glm::dvec3& wi);

// The GGX terms on their own (tests use them).
double ggx_alpha(double roughness);
double ggx_d(double alpha, double n_dot_h);
double smith_v_height_correlated(double alpha, double n_dot_l, double n_dot_v);
double smith_g1(double alpha, double n_dot_v);

// Sampling: a mixture of the cosine-weighted hemisphere (diffuse) and GGX visible normals
// (Heitz 2018, JCGT 7(4)) reflected about the sampled normal (specular), chosen with probability
// specular_probability(). pdf is in solid angle and covers both techniques.
struct BrdfSample {
  glm::dvec3 wi{0.0};
  double pdf = 0.0;         // 0: no sample (wo below the surface, or wi sampled below it)
  glm::dvec3 weight{0.0};  // f cos / pdf
};
double specular_probability(const BrdfParams& m, double n_dot_v);
BrdfSample brdf_sample(const BrdfParams& m, const glm::dvec3& n, const glm::dvec3& wo, double u_select, double u1,
                       double u2);
double brdf_pdf(const BrdfParams& m, const glm::dvec3& n, const glm::dvec3& wo, const glm::dvec3& wi);

// An orthonormal basis around a unit normal (Duff et al. 2017, JCGT 6(1)).
void orthonormal_basis(const glm::dvec3& n, glm::dvec3& t, glm::dvec3& b);

}  // namespace sgb::reference
