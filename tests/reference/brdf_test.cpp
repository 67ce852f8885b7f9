// The reference BRDF and the environment light against quadrature and closed forms (issue 4,
// item 4): GGX normalisation, energy <= 1, reciprocity, sampling consistent with its pdf, the
// power heuristic's weights, the environment's pdf, sampling and lookup convention.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "image/environment_map.h"
#include "reference/brdf.h"
#include "reference/environment_light.h"
#include "reference/path_tracer.h"
#include "reference/rng.h"

using namespace sgb;
using namespace sgb::reference;

namespace {

constexpr double kPi = std::numbers::pi;

glm::dvec3 random_unit(std::mt19937_64& g) {
  std::normal_distribution<double> n;
  glm::dvec3 v(n(g), n(g), n(g));
  return glm::normalize(v);
}

glm::dvec3 random_above(std::mt19937_64& g, const glm::dvec3& n) {
  glm::dvec3 v = random_unit(g);
  return glm::dot(v, n) < 0.0 ? -v : v;
}

// Directional albedo by midpoint quadrature over the hemisphere in (cos theta, phi).
glm::dvec3 albedo_quadrature(const BrdfParams& m, const glm::dvec3& wo, int nmu = 512, int nphi = 1024) {
  const glm::dvec3 n(0.0, 0.0, 1.0);
  glm::dvec3 sum(0.0);
  for (int i = 0; i < nmu; ++i) {
    const double mu = (i + 0.5) / nmu;
    const double s = std::sqrt(1.0 - mu * mu);
    for (int j = 0; j < nphi; ++j) {
      const double phi = 2.0 * kPi * (j + 0.5) / nphi;
      const glm::dvec3 wi(s * std::cos(phi), s * std::sin(phi), mu);
      sum += brdf_eval(m, n, wo, wi) * mu;
    }
  }
  return sum * (2.0 * kPi / (double(nmu) * nphi));
}

struct Estimate {
  glm::dvec3 mean{0.0};
  glm::dvec3 sigma{0.0};  // standard error of the mean
};

Estimate albedo_sampled(const BrdfParams& m, const glm::dvec3& wo, int count, uint64_t seed) {
  const glm::dvec3 n(0.0, 0.0, 1.0);
  glm::dvec3 sum(0.0), sum_sq(0.0);
  for (int i = 0; i < count; ++i) {
    Rng rng(seed, uint64_t(i), 0);
    const BrdfSample s = brdf_sample(m, n, wo, rng.next(), rng.next(), rng.next());
    sum += s.weight;
    sum_sq += s.weight * s.weight;
  }
  Estimate e;
  e.mean = sum / double(count);
  e.sigma = glm::sqrt(glm::max(sum_sq / double(count) - e.mean * e.mean, glm::dvec3(0.0)) / double(count));
  return e;
}

glm::dvec3 direction_at(double cos_theta) {
  return glm::dvec3(std::sqrt(1.0 - cos_theta * cos_theta), 0.0, cos_theta);
}

}  // namespace

TEST(Brdf, GgxNdfIsNormalisedOverProjectedArea) {
  // integral of D(h) (n.h) over the hemisphere = 1, for sharp and rough lobes.
  for (double alpha : {0.02, 0.05, 0.1, 0.3, 0.6, 1.0}) {
    const int steps = 400000;
    double sum = 0.0;
    for (int i = 0; i < steps; ++i) {
      const double theta = (i + 0.5) / steps * (kPi / 2);
      sum += ggx_d(alpha, std::cos(theta)) * std::cos(theta) * std::sin(theta);
    }
    sum *= 2.0 * kPi * (kPi / 2) / steps;
    EXPECT_NEAR(sum, 1.0, 2e-5) << "alpha " << alpha;
  }
}

TEST(Brdf, IsReciprocal) {
  std::mt19937_64 g(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int i = 0; i < 20000; ++i) {
    BrdfParams m{glm::dvec3(u(g), u(g), u(g)), u(g) < 0.3 ? 1.0 : u(g), u(g), u(g) < 0.2 ? 0.0 : 1.0};
    const glm::dvec3 n = random_unit(g), wo = random_above(g, n), wi = random_above(g, n);
    const glm::dvec3 a = brdf_eval(m, n, wo, wi), b = brdf_eval(m, n, wi, wo);
    for (int c = 0; c < 3; ++c) ASSERT_NEAR(a[c], b[c], 1e-12 * std::max(1.0, std::abs(a[c]))) << "sample " << i;
  }
}

TEST(Brdf, IsZeroBelowTheSurfaceAndNonNegative) {
  std::mt19937_64 g(11);
  const BrdfParams m{glm::dvec3(0.8), 0.3, 0.4, 1.0};
  for (int i = 0; i < 10000; ++i) {
    const glm::dvec3 n = random_unit(g), wo = random_unit(g), wi = random_unit(g);
    const glm::dvec3 f = brdf_eval(m, n, wo, wi);
    if (glm::dot(n, wo) <= 0.0 || glm::dot(n, wi) <= 0.0) {
      ASSERT_EQ(f, glm::dvec3(0.0));
      ASSERT_EQ(brdf_pdf(m, n, wo, wi), 0.0);
    } else {
      ASSERT_GE(std::min(f.x, std::min(f.y, f.z)), 0.0);
    }
  }
}

TEST(Brdf, WhiteLambertReflectsEverythingExactly) {
  // specular = 0 leaves baseColor / pi; cosine sampling makes every sample's weight exactly 1.
  const BrdfParams m{glm::dvec3(1.0), 0.0, 1.0, 0.0};
  const glm::dvec3 q = albedo_quadrature(m, direction_at(0.3), 256, 256);
  EXPECT_NEAR(q.x, 1.0, 1e-5);
  const Estimate e = albedo_sampled(m, direction_at(0.3), 1000, 3);
  EXPECT_NEAR(e.mean.x, 1.0, 1e-12);
  EXPECT_NEAR(e.sigma.x, 0.0, 1e-9);
}

TEST(Brdf, GgxEnergyIsAtMostOneAndSamplingAgreesWithQuadrature) {
  // The sampled estimate (f cos / pdf through brdf_sample) must agree with quadrature of
  // brdf_eval, which checks that the sampler draws from its pdf. For the white metal (pure GGX,
  // F = 1) both must stay <= 1: single-scattering GGX loses energy (down to 1 - ln 2 = 0.307 at
  // alpha = 1 and normal incidence, where D = 1 / pi and V = 1 / (2 (1 + n.l))).
  for (double metallic : {0.0, 1.0})
    for (double roughness : {0.35, 0.6, 1.0})
      for (double mu : {0.95, 0.6, 0.25, 0.08}) {
        const BrdfParams m{glm::dvec3(1.0), metallic, roughness, 1.0};
        const glm::dvec3 wo = direction_at(mu);
        const glm::dvec3 q = albedo_quadrature(m, wo);
        const Estimate e = albedo_sampled(m, wo, 200000, 5);
        SCOPED_TRACE(testing::Message() << "metallic " << metallic << " roughness " << roughness << " cos " << mu);
        EXPECT_NEAR(e.mean.x, q.x, 5.0 * e.sigma.x + 2e-3 * q.x);
        if (metallic == 1.0) {
          EXPECT_LE(q.x, 1.0 + 1e-4);
          EXPECT_LE(e.mean.x, 1.0 + 4.0 * e.sigma.x);
          EXPECT_GT(q.x, 0.25);
        }
      }
  // The closed form at alpha = 1, normal incidence: 1 - ln 2.
  const BrdfParams rough_metal{glm::dvec3(1.0), 1.0, 1.0, 1.0};
  EXPECT_NEAR(albedo_quadrature(rough_metal, direction_at(1.0)).x, 1.0 - std::log(2.0), 1e-4);
}

TEST(Brdf, GltfDielectricGainsEnergyAtGrazingAngles) {
  // A property of the glTF model itself, recorded so nobody "fixes" the tracer for it: the
  // Fresnel mix weights the diffuse base by (1 - F(v.h)) per light direction, which does not
  // balance the F(v.h) given to the specular lobe, and a white dielectric reflects more than it
  // receives toward grazing views (1.24 at roughness 0.35, cos 0.08; measured here).
  const BrdfParams m{glm::dvec3(1.0), 0.0, 0.35, 1.0};
  EXPECT_LT(albedo_quadrature(m, direction_at(0.95)).x, 1.0);
  const double grazing = albedo_quadrature(m, direction_at(0.08)).x;
  EXPECT_GT(grazing, 1.2);
  EXPECT_LT(grazing, 1.3);
}

TEST(Brdf, SharpLobesConserveEnergyUnderSampling) {
  // Too sharp for the quadrature grid: only the sampled estimate, whose metal weights are
  // F G2 / G1 <= 1 per sample.
  for (double roughness : {0.03, 0.1, 0.2})
    for (double mu : {0.9, 0.4, 0.1}) {
      const BrdfParams m{glm::dvec3(1.0), 1.0, roughness, 1.0};
      const Estimate e = albedo_sampled(m, direction_at(mu), 100000, 9);
      EXPECT_LE(e.mean.x, 1.0 + 4.0 * e.sigma.x) << roughness << " " << mu;
      EXPECT_GT(e.mean.x, 0.8) << roughness << " " << mu;
    }
}

TEST(Brdf, PdfIntegratesToTheShareOfValidSamples) {
  // Reflecting a visible normal can send the direction below the horizon (often, for rough lobes
  // at grazing views); brdf_sample returns no sample then, the path ends and the estimate stays
  // unbiased. So the pdf over the upper hemisphere integrates to the probability of a valid
  // sample, not to 1, and the two must agree.
  for (double roughness : {0.4, 0.7, 1.0})
    for (double mu : {0.9, 0.3}) {
      const BrdfParams m{glm::dvec3(0.6), 0.5, roughness, 1.0};
      const glm::dvec3 n(0.0, 0.0, 1.0), wo = direction_at(mu);
      const int nmu = 512, nphi = 1024;
      double sum = 0.0;
      for (int i = 0; i < nmu; ++i) {
        const double c = (i + 0.5) / nmu, s = std::sqrt(1.0 - c * c);
        for (int j = 0; j < nphi; ++j) {
          const double phi = 2.0 * kPi * (j + 0.5) / nphi;
          sum += brdf_pdf(m, n, wo, glm::dvec3(s * std::cos(phi), s * std::sin(phi), c));
        }
      }
      sum *= 2.0 * kPi / (double(nmu) * nphi);
      const int count = 200000;
      int valid = 0;
      for (int i = 0; i < count; ++i) {
        Rng rng(4, i, 0);
        valid += brdf_sample(m, n, wo, rng.next(), rng.next(), rng.next()).pdf > 0.0;
      }
      const double p = double(valid) / count, sigma = std::sqrt(p * (1 - p) / count);
      EXPECT_LE(sum, 1.0 + 1e-3) << roughness << " " << mu;
      EXPECT_NEAR(sum, p, 5.0 * sigma + 1e-3) << roughness << " " << mu;
      EXPECT_GE(sum, 1.0 - specular_probability(m, mu) - 1e-3);  // the diffuse lobe never fails
    }
}

TEST(Brdf, SampledPdfMatchesEvaluatedPdf) {
  std::mt19937_64 g(13);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int i = 0; i < 20000; ++i) {
    const BrdfParams m{glm::dvec3(u(g)), u(g), 0.05 + 0.95 * u(g), 1.0};
    const glm::dvec3 n = random_unit(g), wo = random_above(g, n);
    const BrdfSample s = brdf_sample(m, n, wo, u(g), u(g), u(g));
    if (!(s.pdf > 0.0)) continue;
    ASSERT_NEAR(glm::length(s.wi), 1.0, 1e-12);
    ASSERT_NEAR(s.pdf, brdf_pdf(m, n, wo, s.wi), 1e-9 * s.pdf);
    const glm::dvec3 expect = brdf_eval(m, n, wo, s.wi) * glm::dot(n, s.wi) / s.pdf;
    for (int c = 0; c < 3; ++c) ASSERT_NEAR(s.weight[c], expect[c], 1e-9 * std::max(1.0, expect[c]));
  }
}

TEST(Mis, PowerHeuristicWeightsSumToOne) {
  std::mt19937_64 g(17);
  std::uniform_real_distribution<double> e(-30.0, 30.0);
  for (int i = 0; i < 100000; ++i) {
    const double a = std::pow(10.0, e(g) / 3.0), b = std::pow(10.0, e(g) / 3.0);
    ASSERT_NEAR(power_heuristic(a, b) + power_heuristic(b, a), 1.0, 1e-14) << a << " " << b;
  }
  EXPECT_EQ(power_heuristic(0.0, 3.0) + power_heuristic(3.0, 0.0), 1.0);
  EXPECT_EQ(power_heuristic(0.0, 0.0), 0.0);  // neither technique can produce the direction
}

TEST(Mis, WeightsOfTheTracersOwnPdfsSumToOne) {
  // The two pdfs the tracer combines for a direction: environment sampling and BRDF sampling.
  const EnvironmentMap map = load_environment_map(SGB_SCENES_DIR "/rooitou_park_1k.hdr");
  const EnvironmentLight env(map.radiance, 30.0, 1.0);
  std::mt19937_64 g(19);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const BrdfParams m{glm::dvec3(0.7), 0.0, 0.3, 1.0};
  int both = 0;
  for (int i = 0; i < 20000; ++i) {
    const glm::dvec3 n = random_unit(g), wo = random_above(g, n);
    glm::dvec3 wi;
    if (i % 2) {
      wi = env.sample(u(g), u(g), u(g)).wi;
    } else {
      wi = brdf_sample(m, n, wo, u(g), u(g), u(g)).wi;
    }
    const double pl = env.pdf(wi), pb = brdf_pdf(m, n, wo, wi);
    if (pl > 0.0 && pb > 0.0) ++both;
    if (pl > 0.0 || pb > 0.0) {
      ASSERT_NEAR(power_heuristic(pl, pb) + power_heuristic(pb, pl), 1.0, 1e-14);
    }
  }
  EXPECT_GT(both, 5000);
}

TEST(EnvironmentLight, LookupFollowsTheConventionAndRotation) {
  // One bright texel: the direction of its centre (METHOD.md section 5, turned by the rotation)
  // must see it, and every sample must land in its 3x3 neighbourhood (the tent filter).
  ImageF map(64, 32, 3);
  const uint32_t tx = 40, ty = 9;
  for (int c = 0; c < 3; ++c) map.at(tx, ty, c) = 100.0f;
  for (double rotation : {0.0, 90.0, -33.0}) {
    const EnvironmentLight env(map, rotation, 2.0);
    glm::dvec3 d;
    equirect_to_direction((tx + 0.5) / 64.0, (ty + 0.5) / 32.0, d.x, d.y, d.z);
    // The map is looked up at R_y(-a) d_world, so the world direction is R_y(a) d_map.
    const double a = float(rotation) * float(kPi / 180.0);
    const glm::dvec3 world(std::cos(a) * d.x + std::sin(a) * d.z, d.y, -std::sin(a) * d.x + std::cos(a) * d.z);
    EXPECT_NEAR(env.eval(world).x, 200.0, 1e-3) << rotation;
    for (int i = 0; i < 2000; ++i) {
      Rng rng(1, i, 0);
      const EnvironmentLight::Sample s = env.sample(rng.next(), rng.next(), rng.next());
      ASSERT_GT(s.pdf, 0.0);
      ASSERT_GT(glm::dot(s.wi, world), std::cos(3.0 * 2.0 * kPi / 64.0)) << "sample " << i << " rotation " << rotation;
    }
  }
}

TEST(EnvironmentLight, SamplePdfAndRadianceAgreeWithLookups) {
  const EnvironmentMap map = load_environment_map(SGB_SCENES_DIR "/rooitou_park_1k.hdr");
  const EnvironmentLight env(map.radiance, 37.0, 1.5);
  int mismatched_pdf = 0;
  for (int i = 0; i < 50000; ++i) {
    Rng rng(2, i, 0);
    const EnvironmentLight::Sample s = env.sample(rng.next(), rng.next(), rng.next());
    ASSERT_GT(s.pdf, 0.0);
    const glm::dvec3 l = env.eval(s.wi);
    for (int c = 0; c < 3; ++c) ASSERT_NEAR(s.radiance[c], l[c], 1e-8 * std::max(1.0, l[c]));
    // On a texel boundary the round trip through the direction may pick the neighbour.
    if (std::abs(env.pdf(s.wi) - s.pdf) > 1e-9 * s.pdf) ++mismatched_pdf;
  }
  EXPECT_LT(mismatched_pdf, 50);
}

TEST(EnvironmentLight, PdfIntegratesToOneAndSamplingIntegratesTheMap) {
  const EnvironmentMap map = load_environment_map(SGB_SCENES_DIR "/rooitou_park_1k.hdr");
  const EnvironmentLight env(map.radiance, 37.0, 1.0);
  // Quadrature on a grid 3x finer than the texels and offset from them, so it does not line up
  // with the texel grid the pdf is built on.
  const int nu = 3 * 1024 + 1, nv = 3 * 512 + 1;
  double pdf_sum = 0.0, radiance_sum = 0.0;
  for (int j = 0; j < nv; ++j) {
    const double v = (j + 0.5) / nv, theta = kPi * v;
    const double d_omega = (2.0 * kPi / nu) * (kPi / nv) * std::sin(theta);
    for (int i = 0; i < nu; ++i) {
      glm::dvec3 d;
      equirect_to_direction((i + 0.5) / nu, v, d.x, d.y, d.z);
      pdf_sum += env.pdf(d) * d_omega;
      radiance_sum += env.eval(d).y * d_omega;
    }
  }
  EXPECT_NEAR(pdf_sum, 1.0, 2e-3);
  // Monte Carlo with the light's own sampling: E[L / pdf] = integral of L.
  double sum = 0.0, sum_sq = 0.0;
  const int count = 400000;
  for (int i = 0; i < count; ++i) {
    Rng rng(3, i, 0);
    const EnvironmentLight::Sample s = env.sample(rng.next(), rng.next(), rng.next());
    const double x = s.radiance.y / s.pdf;
    sum += x;
    sum_sq += x * x;
  }
  const double mean = sum / count, sigma = std::sqrt((sum_sq / count - mean * mean) / count);
  EXPECT_NEAR(mean, radiance_sum, 4.0 * sigma + 2e-3 * radiance_sum);
  // Importance sampling works: the relative standard deviation per sample stays small even
  // with a sun that holds 68% of the energy in 0.1% of the sphere.
  EXPECT_LT(sigma * std::sqrt(double(count)) / mean, 1.0);
}
