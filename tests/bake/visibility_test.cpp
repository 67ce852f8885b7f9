// The SSDF reference (bake/visibility.h) against a closed form: a vertex on the floor next to an
// infinite wall sees the sky on one side of a great circle, so its SSDF is the signed angle to
// that circle.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "bake/cpu_bake.h"
#include "bake/visibility.h"
#include "shared/hemisphere.h"

using namespace sgb;

TEST(Ssdf, WallHalfSpaceGivesTheSignedAngleToItsGreatCircle) {
  // Vertex 0 at the origin, normal +Y, on a small floor triangle; a wall x = 0.5, 2000 wide:
  // every direction with d.x > 0 hits it (up to the wall's finite size: 2.5e-4 rad), so the
  // visible set is d.x < 0 and the boundary is the great circle d.x = 0.
  Scene s;
  s.positions = {{0, 0, 0}, {-0.1f, 0, 0.1f}, {0.1f, 0, 0.1f}, {0.5f, -1000, -1000}, {0.5f, 1000, -1000},
                 {0.5f, 1000, 1000}, {0.5f, -1000, 1000}};
  s.normals = {{0, 1, 0}, {0, 1, 0}, {0, 1, 0}, {-1, 0, 0}, {-1, 0, 0}, {-1, 0, 0}, {-1, 0, 0}};
  s.triangles = {{0, 1, 2}, {3, 4, 5}, {3, 5, 6}};
  s.materials = {Material{}};
  s.triangle_materials = {0, 0, 0};
  s.bounds_min = glm::vec3(-0.1f, -1000, -1000);
  s.bounds_max = glm::vec3(0.5f, 1000, 1000);
  const EmbreeScene embree(s.positions, s.triangles);
  const uint32_t r = 32;
  bake::MapBakeSettings st;
  st.resolution = r;
  st.normal_offset = 1e-5f;
  std::vector<float> map(r * r);
  bake::bake_maps_embree(s, embree, st, 0, 1, map);
  const std::vector<float> ssdf = bake::ssdf_from_map(map, r);
  const glm::mat3 frame = gpu::sgb_vertex_frame(glm::vec3(0, 1, 0));
  const double spacing = std::sqrt(2.0 * std::numbers::pi / (r * r));
  double worst = 0.0;
  uint32_t visible = 0;
  for (uint32_t j = 0; j < r; ++j)
    for (uint32_t i = 0; i < r; ++i) {
      const glm::vec3 d = frame * gpu::sgb_hemisphere_direction(glm::vec2((i + 0.5f) / r, (j + 0.5f) / r));
      const double expected = -std::asin(double(d.x));  // positive where d.x < 0: visible
      const float got = ssdf[j * r + i];
      ASSERT_EQ(got > 0.0f, d.x < 0.0f) << "texel " << i << "," << j << ": the sign is the class";
      visible += got > 0.0f;
      worst = std::max(worst, std::abs(got - expected));
    }
  // Quantised to texels: within one texel spacing of the exact angle.
  EXPECT_LT(worst, spacing) << "spacing " << spacing;
  EXPECT_GT(visible, r * r / 3);
  EXPECT_LT(visible, 2 * r * r / 3);
}

TEST(Ssdf, OneClassMapsAreFullyVisibleOrOccluded) {
  const std::vector<float> sky(64, 0.0f), closed(64, 0.5f);
  for (float v : bake::ssdf_from_map(sky, 8)) EXPECT_FLOAT_EQ(v, float(std::numbers::pi));
  for (float v : bake::ssdf_from_map(closed, 8)) EXPECT_FLOAT_EQ(v, -float(std::numbers::pi));
}
