#pragma once
// The compute bake of the per-vertex distance maps (issue 5, item 1): the "bake-maps" pass
// (shaders/bake_maps.comp) traces every texel of every vertex's hemisphere map through the device
// BVH, in batches of vertices so that no buffer exceeds a byte budget (and none reaches
// maxStorageBufferRange, 128 MiB on lavapipe). Same rays and encoding as the CPU bake
// (bake/cpu_bake.h), which checks it.
#include <memory>
#include <span>

#include "bake/cpu_bake.h"
#include "frame/device_scene.h"
#include "graph/graph_executor.h"
#include "passes/persistent_buffer.h"
#include "scene/bvh.h"
#include "shared/bake_maps.h"

namespace sgb::bake {

// What bake-maps reads besides the scene: the bake origins' paths down the BVH
// (bvh_origin_path_texels, indexed by scene vertex), the cones of the map's tiles
// (bake_tile_cones) and the BVH's triangles in their three rotations (bvh_rotated_triangles), each
// with its texel buffer view.
struct BakeMapsTables {
  graph::BufferHandle paths;
  VkBufferView path_texels = VK_NULL_HANDLE;  // RGBA32UI
  graph::BufferHandle cones;
  VkBufferView cone_texels = VK_NULL_HANDLE;  // RGBA32F
  graph::BufferHandle rotated_triangles;
  VkBufferView rotated_triangle_texels = VK_NULL_HANDLE;  // RGBA32F
  bool triangle_pairs = false;  // the table is bvh_rotated_triangle_pairs (a BVH built with triangle_pairs)
};

// Those tables for one BVH, its bake origins and a map resolution, uploaded once.
class BakeMapsTableBuffers {
 public:
  BakeMapsTableBuffers(graph::GraphExecutor& executor, const Bvh& bvh, std::span<const glm::vec3> origins,
                       uint32_t resolution);
  BakeMapsTables import(graph::Graph& graph) const;
  uint32_t resolution() const { return resolution_; }
  // Another map resolution: only the cones depend on it (the paths and triangles stay).
  void set_resolution(graph::GraphExecutor& executor, uint32_t resolution);

 private:
  std::unique_ptr<passes::PersistentBuffer> paths_, cones_, rotated_triangles_;
  uint32_t resolution_;
  bool triangle_pairs_ = false;
};

// The BVH the compute bake traces (bake_service, bench_bake): leaves of triangle pairs, which
// bake-maps tests at half the texel loads of two triangles (lib/bvh.glsl). DeviceMapBaker takes
// any BVH of the scene, with pairs or without.
BvhBuildOptions bake_bvh_options();

// Mask tiles (SGB_BAKE_MASK_TILE_W x _H texels, shared/bake_maps.h) across and down an R x R map.
glm::uvec2 bake_mask_tiles(uint32_t resolution);

// For an R x R map, one cone per mask tile (row-major) in the vertex frame: the axis through the
// tile's texel directions and the cosine of the largest angle between it and any of them, widened
// by 1e-3 rad for rounding.
std::vector<gpu::BakeTileCone> bake_tile_cones(uint32_t resolution);

struct BakeMapsOutput {
  graph::BufferHandle maps;          // "distance-maps": params.vertex_count rows of R * R floats
  graph::BufferHandle retrace_list;  // "bake-retrace-list": its first uint counts the rays retraced
  graph::BufferHandle tile_masks;    // "bake-tile-masks": a uvec2 per (row, mask tile), shared/bake_maps.h
};

// Passes "bake-tile-masks" (shaders/bake_tile_masks.comp), "bake-maps" and "bake-maps-retrace"
// (shaders/bake_maps.comp). `scene` is a DeviceScene of the bake origins (its vertex positions are
// the rays' origins); `tables` were built for its BVH, its origins and params.resolution.
BakeMapsOutput add_bake_maps_pass(graph::Graph& graph, const passes::SceneBuffers& scene, const BakeMapsTables& tables,
                                  const gpu::BakeMapsParams& params);

class DeviceMapBaker {
 public:
  DeviceMapBaker(vk::Context& context, const Scene& scene, const Bvh& bvh);
  ~DeviceMapBaker();

  struct Result {
    double gpu_ms = 0.0;             // the passes that make the maps (add_bake_maps_pass)
    double retrace_gpu_ms = 0.0;     // bake-maps-retrace, of gpu_ms
    double visibility_gpu_ms = 0.0;  // the bake-visibility passes
    uint64_t rays = 0;
    uint64_t retraced_rays = 0;  // rays whose stack outgrew the registers, traced again (bake_maps.comp)
    uint32_t batches = 0;
  };
  // Maps of vertices [first, first + count) into `out`, as bake_maps_embree. `max_batch_bytes`
  // bounds the device buffer of one batch. With visibility_resolution > 0, the same graph also
  // runs "bake-visibility" (bake/device_visibility.h) on each batch's maps and writes the SSDF
  // maps (count x R_v^2) into visibility_out: the maps never travel to the host and back.
  Result bake(const MapBakeSettings& settings, uint32_t first, uint32_t count, std::span<float> out,
              uint64_t max_batch_bytes = uint64_t(64) << 20, uint32_t visibility_resolution = 0,
              std::span<float> visibility_out = {});

  // Device memory this baker's allocator has held at most (BVH, vertices, batch buffers).
  vk::MemoryStats memory() const { return allocator_.stats(); }

 private:
  const Scene& scene_;
  vk::Context& context_;
  vk::Allocator allocator_;
  vk::PipelineCache pipelines_;
  graph::GraphExecutor executor_;
  const Bvh& bvh_;
  // The scene with every position replaced by its bake origin (bake_origins) for the offset
  // origins_offset_: the shader's vertex buffer, built at the first bake with that offset.
  std::unique_ptr<DeviceScene> origins_scene_;
  std::vector<glm::vec3> origins_;                // those positions
  std::unique_ptr<BakeMapsTableBuffers> tables_;  // for those origins and the last resolution
  float origins_offset_ = -1.0f;
};

}  // namespace sgb::bake
