#pragma once
// Traces host-given rays through the device BVH with the ray-cast pass: for the traversal tests
// against Embree and the ray benchmark. The BVH is uploaded once; each trace() uploads the rays,
// runs one graph and reads the hits back.
#include <memory>
#include <span>
#include <vector>

#include "frame/device_scene.h"
#include "graph/graph_executor.h"
#include "passes/persistent_buffer.h"
#include "passes/ray_cast_pass.h"
#include "scene/bvh.h"

namespace sgb {

class RayCaster {
 public:
  RayCaster(vk::Context& context, const Bvh& bvh);
  ~RayCaster();

  struct Result {
    std::vector<gpu::RayHit> hits;
    double gpu_ms = 0.0;  // the ray-cast pass alone
  };
  Result trace(std::span<const gpu::Ray> rays, passes::RayQuery query = passes::RayQuery::Closest,
               uint32_t ignore_triangle = SGB_BVH_INVALID);

  // passes::RayCastParams::register_stack_entries for the traces that follow (tests).
  uint32_t register_stack_entries = SGB_BVH_REGISTER_ENTRIES;
  // passes::RayCastParams::descend_to_origin for the traces that follow.
  bool descend_to_origin = false;

 private:
  vk::Context& context_;
  vk::Allocator allocator_;
  vk::PipelineCache pipelines_;
  graph::GraphExecutor executor_;
  DeviceBvh bvh_;
};

}  // namespace sgb
