// The geometry tile rectangle (passes/screen_tiles.h, geometry_tile_rect): every point
// of a box lands in a tile inside it, and the degenerate cases.
#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "passes/screen_tiles.h"

namespace sgb {
namespace {

using Box = std::pair<glm::vec3, glm::vec3>;
using passes::geometry_tile_rect;
using passes::screen_tile_dispatches;

// The tile pixel (x, y) is in, for the direction from the eye, or false when it is off screen.
bool tile_of(const Camera& camera, uint32_t width, uint32_t height, glm::vec3 p, glm::uvec2& tile) {
  const gpu::CameraRays rays = camera_ray_basis(camera, width, height);
  const glm::vec3 dir = p - glm::vec3(rays.eye);
  const float z = glm::dot(dir, glm::vec3(rays.forward));
  if (z <= 0.0f) return false;
  const glm::vec3 right(rays.right), up(rays.up);
  const glm::vec2 ndc(glm::dot(dir, right) / (z * glm::dot(right, right)), -glm::dot(dir, up) / (z * glm::dot(up, up)));
  const glm::vec2 px = glm::floor((ndc * 0.5f + 0.5f) * glm::vec2(width, height));
  if (px.x < 0 || px.y < 0 || px.x >= float(width) || px.y >= float(height)) return false;
  tile = glm::uvec2(px) / glm::uvec2(passes::kScreenTile, passes::kScreenTile);
  return true;
}

TEST(IndirectTiles, EveryPointOfTheBoxesLandsInsideTheRectangle) {
  const Camera camera;  // looks at (0, 0.3, 0) from (1.6, 1.1, 2.2)
  const uint32_t width = 203, height = 117;  // not multiples of the tile size
  const std::vector<Box> boxes{{{-0.2f, 0.0f, -0.3f}, {0.1f, 0.5f, 0.0f}}, {{0.3f, 0.1f, 0.2f}, {0.35f, 0.2f, 0.3f}}};
  const glm::uvec4 rect = geometry_tile_rect(camera, width, height, boxes);
  ASSERT_LT(rect.x, rect.z);
  ASSERT_LT(rect.y, rect.w);
  // The boxes are small on screen: the rectangle leaves tiles out (else the check says nothing).
  const uint32_t tiles_x = (width + 7) / 8, tiles_y = (height + 7) / 8;
  EXPECT_LT((rect.z - rect.x) * (rect.w - rect.y), tiles_x * tiles_y / 2);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  int seen = 0;
  for (const Box& b : boxes)
    for (int i = 0; i < 2000; ++i) {
      const glm::vec3 p = b.first + glm::vec3(u(rng), u(rng), u(rng)) * (b.second - b.first);
      glm::uvec2 tile;
      if (!tile_of(camera, width, height, p, tile)) continue;
      ++seen;
      EXPECT_TRUE(tile.x >= rect.x && tile.x < rect.z && tile.y >= rect.y && tile.y < rect.w)
          << "point (" << p.x << ", " << p.y << ", " << p.z << ") in tile " << tile.x << ", " << tile.y;
    }
  EXPECT_GT(seen, 3000);
}

TEST(IndirectTiles, ABoxReachingBehindTheCameraCoversEveryTile) {
  const Camera camera;
  const std::vector<Box> boxes{{{-5.0f, -1.0f, -5.0f}, {5.0f, 0.0f, 5.0f}}};  // a floor under the camera
  EXPECT_EQ(geometry_tile_rect(camera, 64, 48, boxes), glm::uvec4(0, 0, 8, 6));
}

TEST(IndirectTiles, NoBoxesMeansEveryTileAndABoxOffScreenNone) {
  const Camera camera;
  EXPECT_EQ(geometry_tile_rect(camera, 64, 48, {}), glm::uvec4(0, 0, 8, 6));
  // Far to the camera's left (its right is roughly (0.8, 0, -0.6)): projects left of the screen.
  const std::vector<Box> left{{{-20.0f, 0.0f, 10.0f}, {-19.0f, 1.0f, 11.0f}}};
  const glm::uvec4 r = geometry_tile_rect(camera, 64, 48, left);
  EXPECT_TRUE(r.z <= r.x || r.w <= r.y) << r.x << " " << r.y << " " << r.z << " " << r.w;
}

TEST(IndirectTiles, TheDispatchesCoverEveryTileOnce) {
  const uint32_t width = 203, height = 117, tiles_x = 26, tiles_y = 15;
  for (const glm::uvec4 rect : {glm::uvec4(3, 2, 20, 9), glm::uvec4(0, 0, 26, 15), glm::uvec4(0, 4, 26, 15),
                                glm::uvec4(5, 5, 5, 9), glm::uvec4(25, 14, 26, 15)}) {
    std::vector<int> count(tiles_x * tiles_y, 0);
    for (const passes::TileDispatch& d : screen_tile_dispatches(rect, width, height))
      for (uint32_t y = d.tiles.y; y < d.tiles.w; ++y)
        for (uint32_t x = d.tiles.x; x < d.tiles.z; ++x) {
          ++count[y * tiles_x + x];
          const bool inside = x >= rect.x && x < rect.z && y >= rect.y && y < rect.w;
          EXPECT_EQ(d.background, !inside) << x << ", " << y;
        }
    for (int c : count) EXPECT_EQ(c, 1) << rect.x << " " << rect.y << " " << rect.z << " " << rect.w;
  }
}

}  // namespace
}  // namespace sgb
