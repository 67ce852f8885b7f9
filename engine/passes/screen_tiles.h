#pragma once
// Screen tiles: the rectangle of 8x8-pixel tiles a scene's geometry may cover, and the dispatches
// that shade it with one pipeline and the bands around it with a background variant. On lavapipe
// every lane of a work group pays for the whole shader, sky or not (it runs both sides of every
// branch): indirect-gather and sg-direct skip the sky's tiles this way.
#include <cstdint>
#include <optional>
#include <span>
#include <utility>
#include <vector>

#include <glm/glm.hpp>

#include "graph/graph_executor.h"
#include "scene/camera.h"

namespace sgb::passes {

inline constexpr uint32_t kScreenTile = 8;  // pixels per side: the work group of both passes

// Every tile of a width x height image: [0, tiles_x) x [0, tiles_y).
glm::uvec4 all_screen_tiles(uint32_t width, uint32_t height);

// The tiles that the projections of `boxes` may cover, as a rectangle [x0, x1) x [y0, y1) in
// tiles (x1 <= x0 when none): conservative, with one tile of margin; every tile when a box
// reaches the camera's plane or behind it, or when there are no boxes.
glm::uvec4 geometry_tile_rect(const Camera& camera, uint32_t width, uint32_t height,
                              std::span<const std::pair<glm::vec3, glm::vec3>> boxes);

struct TileDispatch {
  glm::uvec4 tiles;  // [x0, x1) x [y0, y1)
  bool background;   // a band around the geometry's rectangle
};

// The geometry's rectangle (unless empty), then the bands around it (above, below, left, right;
// empty ones left out): every tile of a width x height image exactly once. No rectangle: every
// tile is the geometry's.
std::vector<TileDispatch> screen_tile_dispatches(std::optional<glm::uvec4> rect, uint32_t width, uint32_t height);

// Binds each dispatch's pipeline (pipeline(background)) with descriptors(), pushes `push` with
// tile_x / tile_y set to its first tile, and dispatches one work group per tile.
template <class Push, class Descriptors, class Pipeline>
void dispatch_screen_tiles(graph::PassContext& ctx, std::span<const TileDispatch> dispatches, const Push& push,
                           Descriptors&& descriptors, Pipeline&& pipeline) {
  for (const TileDispatch& d : dispatches) {
    vk::ComputePipeline& p = pipeline(d.background);
    Push pc = push;
    pc.tile_x = d.tiles.x;
    pc.tile_y = d.tiles.y;
    ctx.bind(p, descriptors());
    ctx.push_constants(p, pc);
    ctx.dispatch(d.tiles.z - d.tiles.x, d.tiles.w - d.tiles.y);
  }
}

}  // namespace sgb::passes
