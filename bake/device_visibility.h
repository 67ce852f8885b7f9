#pragma once
// The SSDF on the device (issue 5, item 3): the "bake-visibility" pass
// (shaders/bake_visibility.comp, layout and steps in shaders/shared/bake_visibility.h) turns rows
// of R x R encoded distance maps into rows of R_v x R_v SSDF values, the same numbers as the host
// path (bake/visibility.h: visibility_mask, then BoundarySsdf) up to the rounding of the texel
// directions, which the shader computes itself. Two ways in: chained after "bake-maps" in one
// graph (add_bake_visibility_pass on its "distance-maps"), or from maps in host memory
// (DeviceVisibilityBaker::run, which uploads and reads back in batches).
#include <span>

#include "graph/graph_executor.h"
#include "shared/bake_visibility.h"
#include "vk/context.h"

namespace sgb::bake {

// The pass's parameters for `vertex_count` rows of R x R maps at R_v. Throws sgb::InputError for
// a bad R_v (check_visibility_resolution) or one above SGB_BAKE_VISIBILITY_MAX_RESOLUTION (64:
// the shared-memory lists), sgb::Error for more rows than one dispatch has groups (65535).
gpu::BakeVisibilityParams bake_visibility_params(uint32_t vertex_count, uint32_t map_resolution,
                                                 uint32_t visibility_resolution);

// Pass "bake-visibility": reads `maps` (at least vertex_count rows of R * R floats), returns
// "visibility-ssdf" (vertex_count rows of R_v * R_v floats). `params` from bake_visibility_params.
// Throws sgb::Error when `maps` is smaller than the rows need.
graph::BufferHandle add_bake_visibility_pass(graph::Graph& graph, graph::BufferHandle maps,
                                             const gpu::BakeVisibilityParams& params);

class DeviceVisibilityBaker {
 public:
  explicit DeviceVisibilityBaker(vk::Context& context);
  ~DeviceVisibilityBaker();

  struct Result {
    double gpu_ms = 0.0;  // the bake-visibility passes alone
    uint32_t batches = 0;
  };
  // `maps`: `vertices` rows of R x R encoded distances; `out`: `vertices` rows of R_v x R_v SSDF
  // values. Each batch uploads at most `max_batch_bytes` of maps (and never more than
  // maxStorageBufferRange or 65535 rows), runs the pass and reads back. Throws as
  // bake_visibility_params, and sgb::Error for spans of the wrong size or a budget below one map.
  Result run(std::span<const float> maps, uint32_t vertices, uint32_t map_resolution, uint32_t visibility_resolution,
             std::span<float> out, uint64_t max_batch_bytes = uint64_t(64) << 20);

  // Device memory this baker's allocator has held at most (staging and batch buffers).
  vk::MemoryStats memory() const { return allocator_.stats(); }

 private:
  vk::Context& context_;
  vk::Allocator allocator_;
  vk::PipelineCache pipelines_;
  graph::GraphExecutor executor_;
};

}  // namespace sgb::bake
