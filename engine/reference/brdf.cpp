#include "reference/brdf.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace sgb::reference {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kF0 = 0.04;

double schlick_weight(double v_dot_h) {
  const double m = std::clamp(1.0 - v_dot_h, 0.0, 1.0);
  const double m2 = m * m;
  return m2 * m2 * m;
}

double luminance(const glm::dvec3& c) { return 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z; }

}  // namespace

double ggx_alpha(double roughness) {
  const double r = std::clamp(roughness, 0.0, 1.0);
  return std::max(r * r, kMinAlpha);
}

double ggx_d(double alpha, double n_dot_h) {
  if (n_dot_h <= 0.0) return 0.0;
  const double a2 = alpha * alpha;
  const double d = n_dot_h * n_dot_h * (a2 - 1.0) + 1.0;
  return a2 / (kPi * d * d);
}

double smith_v_height_correlated(double alpha, double n_dot_l, double n_dot_v) {
  const double a2 = alpha * alpha;
  const double gv = n_dot_l * std::sqrt(n_dot_v * n_dot_v * (1.0 - a2) + a2);
  const double gl = n_dot_v * std::sqrt(n_dot_l * n_dot_l * (1.0 - a2) + a2);
  // G2 / (4 |n.l| |n.v|) with G2 = 1 / (1 + Lambda(v) + Lambda(l)) (Heitz 2014, eq. 99).
  const double sum = gv + gl;
  return sum > 0.0 ? 0.5 / sum : 0.0;
}

double smith_g1(double alpha, double n_dot_v) {
  if (n_dot_v <= 0.0) return 0.0;
  const double a2 = alpha * alpha;
  return 2.0 * n_dot_v / (n_dot_v + std::sqrt(a2 + (1.0 - a2) * n_dot_v * n_dot_v));
}

glm::dvec3 brdf_eval(const BrdfParams& m, const glm::dvec3& n, const glm::dvec3& wo, const glm::dvec3& wi) {
  const double n_dot_l = glm::dot(n, wi);
  const double n_dot_v = glm::dot(n, wo);
  if (n_dot_l <= 0.0 || n_dot_v <= 0.0) return glm::dvec3(0.0);
  const glm::dvec3 h = glm::normalize(wi + wo);
  const double v_dot_h = std::abs(glm::dot(wo, h));
  const double alpha = ggx_alpha(m.roughness);
  const double specular_brdf = ggx_d(alpha, glm::dot(n, h)) * smith_v_height_correlated(alpha, n_dot_l, n_dot_v);
  const double fw = schlick_weight(v_dot_h);
  const double fresnel = m.specular * (kF0 + (1.0 - kF0) * fw);
  const glm::dvec3 dielectric = (1.0 - fresnel) * m.base_color / kPi + glm::dvec3(fresnel * specular_brdf);
  const glm::dvec3 metal = specular_brdf * (m.base_color + (1.0 - m.base_color) * fw);
  return glm::mix(dielectric, metal, m.metallic);
}

void orthonormal_basis(const glm::dvec3& n, glm::dvec3& t, glm::dvec3& b) {
  const double sign = std::copysign(1.0, n.z);
  const double a = -1.0 / (sign + n.z);
  const double c = n.x * n.y * a;
  t = glm::dvec3(1.0 + sign * n.x * n.x * a, sign * c, -sign * n.x);
  b = glm::dvec3(c, sign + n.y * n.y * a, -n.y);
}

double specular_probability(const BrdfParams& m, double n_dot_v) {
  const double fresnel = m.specular * (kF0 + (1.0 - kF0) * schlick_weight(std::clamp(n_dot_v, 0.0, 1.0)));
  const double w_specular = fresnel * (1.0 - m.metallic) + m.metallic;
  const double w_diffuse = (1.0 - m.metallic) * (1.0 - fresnel) * luminance(m.base_color);
  if (w_specular <= 0.0) return 0.0;
  if (w_diffuse <= 0.0) return 1.0;
  // Both lobes exist: keep either technique from starving (glossy highlights on a bright
  // diffuse base would otherwise get 5% of the samples).
  return std::clamp(w_specular / (w_specular + w_diffuse), 0.1, 0.9);
}

namespace {

// Heitz 2018, "Sampling the GGX Distribution of Visible Normals": v in the local frame (z = n).
glm::dvec3 sample_visible_normal(const glm::dvec3& v, double alpha, double u1, double u2) {
  const glm::dvec3 vh = glm::normalize(glm::dvec3(alpha * v.x, alpha * v.y, v.z));
  const double len2 = vh.x * vh.x + vh.y * vh.y;
  const glm::dvec3 t1 = len2 > 0.0 ? glm::dvec3(-vh.y, vh.x, 0.0) / std::sqrt(len2) : glm::dvec3(1.0, 0.0, 0.0);
  const glm::dvec3 t2 = glm::cross(vh, t1);
  const double r = std::sqrt(u1);
  const double phi = 2.0 * kPi * u2;
  const double p1 = r * std::cos(phi);
  double p2 = r * std::sin(phi);
  const double s = 0.5 * (1.0 + vh.z);
  p2 = (1.0 - s) * std::sqrt(std::max(0.0, 1.0 - p1 * p1)) + s * p2;
  const glm::dvec3 nh = p1 * t1 + p2 * t2 + std::sqrt(std::max(0.0, 1.0 - p1 * p1 - p2 * p2)) * vh;
  return glm::normalize(glm::dvec3(alpha * nh.x, alpha * nh.y, std::max(0.0, nh.z)));
}

double specular_pdf(double alpha, double n_dot_v, double n_dot_h) {
  // pdf(wi) = D_v(h) / (4 v.h) with D_v(h) = G1(v) (v.h) D(h) / (n.v): the v.h cancel.
  return smith_g1(alpha, n_dot_v) * ggx_d(alpha, n_dot_h) / (4.0 * n_dot_v);
}

}  // namespace

double brdf_pdf(const BrdfParams& m, const glm::dvec3& n, const glm::dvec3& wo, const glm::dvec3& wi) {
  const double n_dot_v = glm::dot(n, wo);
  const double n_dot_l = glm::dot(n, wi);
  if (n_dot_v <= 0.0 || n_dot_l <= 0.0) return 0.0;
  const double ps = specular_probability(m, n_dot_v);
  double pdf = (1.0 - ps) * n_dot_l / kPi;
  if (ps > 0.0) {
    const glm::dvec3 h = glm::normalize(wi + wo);
    pdf += ps * specular_pdf(ggx_alpha(m.roughness), n_dot_v, glm::dot(n, h));
  }
  return pdf;
}

BrdfSample brdf_sample(const BrdfParams& m, const glm::dvec3& n, const glm::dvec3& wo, double u_select, double u1,
                       double u2) {
  BrdfSample out;
  const double n_dot_v = glm::dot(n, wo);
  if (n_dot_v <= 0.0) return out;
  glm::dvec3 t, b;
  orthonormal_basis(n, t, b);
  const double ps = specular_probability(m, n_dot_v);
  if (u_select < ps) {
    const glm::dvec3 v_local(glm::dot(wo, t), glm::dot(wo, b), n_dot_v);
    const glm::dvec3 h_local = sample_visible_normal(v_local, ggx_alpha(m.roughness), u1, u2);
    const glm::dvec3 h = h_local.x * t + h_local.y * b + h_local.z * n;
    out.wi = 2.0 * glm::dot(wo, h) * h - wo;
  } else {
    const double r = std::sqrt(u1);
    const double phi = 2.0 * kPi * u2;
    const double z = std::sqrt(std::max(0.0, 1.0 - u1));
    out.wi = r * std::cos(phi) * t + r * std::sin(phi) * b + z * n;
  }
  const double len = glm::length(out.wi);
  if (!(len > 0.0)) return BrdfSample{};
  out.wi /= len;
  out.pdf = brdf_pdf(m, n, wo, out.wi);
  if (!(out.pdf > 0.0)) return BrdfSample{};
  out.weight = brdf_eval(m, n, wo, out.wi) * (glm::dot(n, out.wi) / out.pdf);
  return out;
}

}  // namespace sgb::reference
