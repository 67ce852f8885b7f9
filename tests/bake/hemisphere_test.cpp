// The distance maps' geometry (shaders/shared/hemisphere.h): the vertex frame, the equal-area
// hemisphere mapping and its round trip, the distance encoding.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "shared/hemisphere.h"

using namespace sgb::gpu;

namespace {

glm::vec3 random_unit(std::mt19937& g) {
  std::normal_distribution<float> n;
  for (;;) {
    glm::vec3 v(n(g), n(g), n(g));
    if (glm::dot(v, v) > 1e-6f) return glm::normalize(v);
  }
}

}  // namespace

TEST(VertexFrame, IsOrthonormalRightHandedAndHasTheNormalAsZ) {
  std::mt19937 g(1);
  // Axes, and normals next to the branch at z = 0 and the poles.
  std::vector<glm::vec3> normals = {{0, 0, 1}, {0, 0, -1}, {1, 0, 0}, {0, 1, 0}, {0, 1, -0.0f}, {0, -1, 1e-8f},
                                    {1, 0, -1e-8f}, {1e-4f, 0, -1}, {0, 1e-4f, 1}};
  for (int i = 0; i < 100000; ++i) normals.push_back(random_unit(g));
  for (const glm::vec3& raw : normals) {
    const glm::vec3 n = glm::normalize(raw);
    const glm::mat3 f = sgb_vertex_frame(n);
    ASSERT_EQ(f[2], n);
    EXPECT_NEAR(glm::length(f[0]), 1.0f, 2e-6f);
    EXPECT_NEAR(glm::length(f[1]), 1.0f, 2e-6f);
    EXPECT_NEAR(glm::dot(f[0], f[1]), 0.0f, 2e-6f);
    EXPECT_NEAR(glm::dot(f[0], n), 0.0f, 2e-6f);
    EXPECT_NEAR(glm::dot(f[1], n), 0.0f, 2e-6f);
    EXPECT_GT(glm::dot(glm::cross(f[0], f[1]), n), 0.999f);
    ASSERT_TRUE(std::isfinite(f[0].x + f[0].y + f[0].z + f[1].x + f[1].y + f[1].z)) << n.x << " " << n.y << " " << n.z;
  }
}

TEST(HemisphereMapping, RoundTripsEveryTexelCentre) {
  for (uint32_t r : {32u, 64u, 128u}) {
    float worst = 0.0f;
    for (uint32_t j = 0; j < r; ++j)
      for (uint32_t i = 0; i < r; ++i) {
        const glm::vec2 s((i + 0.5f) / r, (j + 0.5f) / r);
        const glm::vec3 l = sgb_hemisphere_direction(s);
        ASSERT_NEAR(glm::length(l), 1.0f, 1e-6f);
        ASSERT_GE(l.z, 0.0f);
        const glm::vec2 back = sgb_hemisphere_coordinate(l);
        worst = std::max(worst, glm::length(back - s) * float(r));
        // Back to the same texel, whatever the rounding.
        ASSERT_EQ(uint32_t(back.x * r), i);
        ASSERT_EQ(uint32_t(back.y * r), j);
      }
    EXPECT_LT(worst, 1e-3f) << "worst round-trip error in texels at resolution " << r;
  }
}

TEST(HemisphereMapping, CoversTheHemisphereAndRoundTripsDirections) {
  std::mt19937 g(2);
  for (int k = 0; k < 200000; ++k) {
    glm::vec3 l = random_unit(g);
    l.z = std::abs(l.z);
    const glm::vec2 s = sgb_hemisphere_coordinate(l);
    ASSERT_GE(s.x, 0.0f);
    ASSERT_LE(s.x, 1.0f);
    ASSERT_GE(s.y, 0.0f);
    ASSERT_LE(s.y, 1.0f);
    const glm::vec3 back = sgb_hemisphere_direction(s);
    ASSERT_LT(glm::length(back - l), 3e-6f) << l.x << " " << l.y << " " << l.z;
  }
}

TEST(HemisphereMapping, IsEqualArea) {
  // The solid angle of a texel, by subdividing it finely: 2 pi / R^2 for every texel.
  const uint32_t r = 16, sub = 64;
  double total = 0.0, worst = 0.0;
  for (uint32_t j = 0; j < r; ++j)
    for (uint32_t i = 0; i < r; ++i) {
      double omega = 0.0;
      for (uint32_t b = 0; b < sub; ++b)
        for (uint32_t a = 0; a < sub; ++a) {
          // Spherical quad of the sub-cell's corners, as two triangles (Van Oosterom and Strackee).
          const auto dir = [&](uint32_t da, uint32_t db) {
            return glm::dvec3(sgb_hemisphere_direction(
                glm::vec2((i + (a + da) / double(sub)) / r, (j + (b + db) / double(sub)) / r)));
          };
          const glm::dvec3 p0 = dir(0, 0), p1 = dir(1, 0), p2 = dir(1, 1), p3 = dir(0, 1);
          const auto tri = [](glm::dvec3 x, glm::dvec3 y, glm::dvec3 z) {
            const double num = glm::dot(x, glm::cross(y, z));
            const double den = 1.0 + glm::dot(x, y) + glm::dot(y, z) + glm::dot(z, x);
            return std::abs(2.0 * std::atan2(num, den));
          };
          omega += tri(p0, p1, p2) + tri(p0, p2, p3);
        }
      total += omega;
      worst = std::max(worst, std::abs(omega / (2.0 * std::numbers::pi / (r * r)) - 1.0));
    }
  EXPECT_NEAR(total, 2.0 * std::numbers::pi, 1e-4);
  EXPECT_LT(worst, 2e-3) << "largest relative deviation of a texel's solid angle";
}

TEST(DistanceEncoding, RoundTripsAndMissesAreZero) {
  const float scale = 0.4f, diagonal = 4.0f;
  const float miss_below = sgb_miss_threshold(scale, diagonal);
  EXPECT_EQ(sgb_encode_distance(0.0f, scale), 1.0f);
  EXPECT_EQ(sgb_encode_distance(INFINITY, scale), 0.0f);
  EXPECT_LT(sgb_decode_distance(0.0f, scale, miss_below), 0.0f);
  EXPECT_LT(sgb_decode_distance(miss_below, scale, miss_below), 0.0f);
  EXPECT_EQ(sgb_decode_distance(1.2f, scale, miss_below), 0.0f);  // PCA overshoot is contact
  for (float d : {1e-4f, 0.01f, 0.4f, 3.0f, 3.99f}) {
    const float back = sgb_decode_distance(sgb_encode_distance(d, scale), scale, miss_below);
    EXPECT_NEAR(back, d, 2e-6f * std::max(1.0f, d) + 1e-6f * d * d / scale) << d;
  }
  // Beyond the diagonal nothing is hit.
  EXPECT_LT(sgb_decode_distance(sgb_encode_distance(4.5f, scale), scale, miss_below), 0.0f);
}

TEST(HemisphereMapping, PolynomialTrigonometryMatchesTheLibrary) {
  for (int i = -1000; i <= 1000; ++i) {
    const float x = 0.78539816f * float(i) / 1000.0f;
    EXPECT_NEAR(sgb_sin_quarter(x), std::sin(double(x)), 1.5e-7);
    EXPECT_NEAR(sgb_cos_quarter(x), std::cos(double(x)), 1.5e-7);
    const float v = float(i) / 1000.0f;
    EXPECT_NEAR(sgb_atan_unit(v), std::atan(double(v)), 2.5e-7);
  }
}
