// The CPU bake (bake/cpu_bake.h) against closed forms: a vertex at the centre of a closed box's
// floor sees every wall at a distance known per direction; a vertex under an open sky sees nothing.
#include <gtest/gtest.h>

#include <cmath>

#include "bake/cpu_bake.h"
#include "core/error.h"
#include "shared/hemisphere.h"
#include "support/closed_box.h"
#include "support/test_helpers.h"

using namespace sgb;

TEST(CpuBake, BoxWallsAtTheirExactDistances) {
  const Scene s = test::closed_box();
  const EmbreeScene embree(s.positions, s.triangles);
  bake::MapBakeSettings st;
  st.resolution = 32;
  st.distance_scale = 0.5f;
  st.normal_offset = 1e-5f;
  std::vector<float> map(32 * 32);
  EXPECT_EQ(bake::bake_maps_embree(s, embree, st, 4, 1, map), 32u * 32u);
  const glm::mat3 frame = gpu::sgb_vertex_frame(glm::vec3(0, 1, 0));
  double worst = 0.0;
  for (uint32_t j = 0; j < 32; ++j)
    for (uint32_t i = 0; i < 32; ++i) {
      const glm::vec3 d = frame * gpu::sgb_hemisphere_direction(glm::vec2((i + 0.5f) / 32, (j + 0.5f) / 32));
      ASSERT_GT(d.y, 0.0f);
      // From (0, offset, 0): the nearest of ceiling and walls.
      double t = (2.0 - 1e-5) / d.y;
      if (std::abs(d.x) > 0) t = std::min(t, 1.0 / std::abs(d.x));
      if (std::abs(d.z) > 0) t = std::min(t, 1.0 / std::abs(d.z));
      const float y = map[j * 32 + i];
      ASSERT_GT(y, 0.0f) << "the box is closed: no texel may miss";
      const double decoded = gpu::sgb_decode_distance(y, 0.5f, 0.0f);
      worst = std::max(worst, std::abs(decoded - t) / t);
    }
  EXPECT_LT(worst, 1e-5) << "largest relative distance error";
}

TEST(CpuBake, OpenSkyMissesEverywhere) {
  Scene s = test::closed_box();
  s.triangles.resize(8);  // the floor only
  s.triangle_materials.resize(8);
  const EmbreeScene embree(s.positions, s.triangles);
  bake::MapBakeSettings st;
  st.resolution = 16;
  std::vector<float> maps(9 * 16 * 16, -1.0f);
  bake::bake_maps_embree(s, embree, st, 0, 9, maps);
  for (float y : maps) ASSERT_EQ(y, 0.0f);
}

// A wall standing on a floor: the wall's bottom corner (0, 0, -1) has the normal -X, so moving it
// along the normal leaves it on the floor's plane. Its rays must find the floor right below
// (contact: encoded near 1) and nothing above it (the sky), not the floor at t = 0 everywhere.
TEST(CpuBake, AVertexOnTheFloorSeesTheFloorBelowAndTheSkyAbove) {
  Scene s;
  const auto quad = [&](glm::vec3 a, glm::vec3 b, glm::vec3 c, glm::vec3 d, glm::vec3 n) {
    const uint32_t k = uint32_t(s.positions.size());
    for (const glm::vec3& p : {a, b, c, d}) {
      s.positions.push_back(p);
      s.normals.push_back(n);
    }
    s.triangles.push_back({k, k + 1, k + 2});
    s.triangles.push_back({k, k + 2, k + 3});
  };
  quad({0, 0, -1}, {0, 1, -1}, {0, 1, 1}, {0, 0, 1}, {-1, 0, 0});          // the wall, facing -X; vertex 0
  quad({-10, 0, -10}, {-10, 0, 10}, {1, 0, 10}, {1, 0, -10}, {0, 1, 0});   // the floor
  s.materials = {Material{}};
  s.triangle_materials.assign(s.triangles.size(), 0);
  s.bounds_min = glm::vec3(-10, 0, -10);
  s.bounds_max = glm::vec3(1, 1, 10);
  const EmbreeScene embree(s.positions, s.triangles);
  bake::MapBakeSettings st;
  st.resolution = 32;
  std::vector<float> map(32 * 32);
  bake::bake_maps_embree(s, embree, st, 0, 1, map);
  const glm::vec3 o = bake::bake_origins(s, bake::default_normal_offset(s))[0];
  EXPECT_GT(o.y, 0.0f) << "the origin left the floor's plane";
  EXPECT_LT(o.x, 0.0f) << "and the wall's";
  const glm::mat3 frame = gpu::sgb_vertex_frame(glm::vec3(-1, 0, 0));
  uint32_t below = 0, above = 0;
  for (uint32_t j = 0; j < 32; ++j)
    for (uint32_t i = 0; i < 32; ++i) {
      const glm::vec3 d = frame * gpu::sgb_hemisphere_direction(glm::vec2((i + 0.5f) / 32, (j + 0.5f) / 32));
      const float y = map[j * 32 + i];
      if (d.y < -0.05f) {
        ++below;
        EXPECT_GT(y, 0.99f) << "texel " << i << "," << j << " goes into the floor";
      } else if (d.y > 0.05f) {
        ++above;
        EXPECT_EQ(y, 0.0f) << "texel " << i << "," << j << " goes up into the sky";
      }
    }
  EXPECT_GT(below, 300u);
  EXPECT_GT(above, 300u);
}

TEST(CpuBake, BadRangesAndSizesAreErrors) {
  const Scene s = test::closed_box();
  const EmbreeScene embree(s.positions, s.triangles);
  bake::MapBakeSettings st;
  st.resolution = 8;
  std::vector<float> out(64);
  EXPECT_NE(test::thrown_message<Error>([&] { bake::bake_maps_embree(s, embree, st, uint32_t(s.positions.size()), 1, out); })
                .find("outside the scene"),
            std::string::npos);
  std::vector<float> small(10);
  EXPECT_NE(test::thrown_message<Error>([&] { bake::bake_maps_embree(s, embree, st, 0, 1, small); }).find("expected 64"),
            std::string::npos);
}
