#include "passes/screen_tiles.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace sgb::passes {

glm::uvec4 all_screen_tiles(uint32_t width, uint32_t height) {
  return glm::uvec4(0, 0, (width + kScreenTile - 1) / kScreenTile, (height + kScreenTile - 1) / kScreenTile);
}

glm::uvec4 geometry_tile_rect(const Camera& camera, uint32_t width, uint32_t height,
                              std::span<const std::pair<glm::vec3, glm::vec3>> boxes) {
  const glm::uvec4 all = all_screen_tiles(width, height);
  const uint32_t tiles_x = all.z, tiles_y = all.w;
  const gpu::CameraRays rays = camera_ray_basis(camera, width, height);
  const glm::vec3 eye(rays.eye), right(rays.right), up(rays.up), fwd(rays.forward);
  const float right2 = glm::dot(right, right), up2 = glm::dot(up, up);
  // The screen position in pixels, before the floor, as indirect_gather.comp projects x_k.
  glm::vec2 lo(std::numeric_limits<float>::max()), hi(std::numeric_limits<float>::lowest());
  for (const auto& [bmin, bmax] : boxes)
    for (int c = 0; c < 8; ++c) {
      const glm::vec3 corner((c & 1) ? bmax.x : bmin.x, (c & 2) ? bmax.y : bmin.y, (c & 4) ? bmax.z : bmin.z);
      const glm::vec3 dir = corner - eye;
      const float z = glm::dot(dir, fwd);
      // A corner at or behind the camera's plane: the box's projection is unbounded.
      if (!(z > 1e-6f * glm::length(dir))) return all;
      const glm::vec2 ndc(glm::dot(dir, right) / (z * right2), -glm::dot(dir, up) / (z * up2));
      const glm::vec2 px = (ndc * 0.5f + 0.5f) * glm::vec2(width, height);
      lo = glm::min(lo, px);
      hi = glm::max(hi, px);
    }
  if (boxes.empty() || !(lo.x <= hi.x && lo.y <= hi.y)) return boxes.empty() ? all : glm::uvec4(0);
  // Tiles, one of margin on every side (the projection of a box holds its triangles' projections;
  // the margin covers the rounding of the shader's camera rays).
  const auto tile = [](float v, uint32_t size, uint32_t count, int margin) {
    const float t = std::floor(v / float(size)) + float(margin);
    return uint32_t(std::clamp(t, 0.0f, float(count)));
  };
  const uint32_t x0 = tile(lo.x, kScreenTile, tiles_x, -1), y0 = tile(lo.y, kScreenTile, tiles_y, -1);
  const uint32_t x1 = tile(hi.x, kScreenTile, tiles_x, 2), y1 = tile(hi.y, kScreenTile, tiles_y, 2);
  if (x1 <= x0 || y1 <= y0) return glm::uvec4(0);
  return glm::uvec4(x0, y0, x1, y1);
}

std::vector<TileDispatch> screen_tile_dispatches(std::optional<glm::uvec4> geometry, uint32_t width, uint32_t height) {
  const glm::uvec4 all = all_screen_tiles(width, height);
  const uint32_t tiles_x = all.z, tiles_y = all.w;
  glm::uvec4 rect = geometry.value_or(all);
  std::vector<TileDispatch> out;
  const auto add = [&](uint32_t x0, uint32_t y0, uint32_t x1, uint32_t y1, bool background) {
    if (x0 < x1 && y0 < y1) out.push_back({glm::uvec4(x0, y0, x1, y1), background});
  };
  if (!(rect.x < rect.z && rect.y < rect.w)) {
    add(0, 0, tiles_x, tiles_y, true);
    return out;
  }
  rect = glm::min(rect, glm::uvec4(tiles_x, tiles_y, tiles_x, tiles_y));
  add(rect.x, rect.y, rect.z, rect.w, false);
  add(0, 0, tiles_x, rect.y, true);            // above
  add(0, rect.w, tiles_x, tiles_y, true);      // below
  add(0, rect.y, rect.x, rect.w, true);        // left
  add(rect.z, rect.y, tiles_x, rect.w, true);  // right
  return out;
}

}  // namespace sgb::passes
