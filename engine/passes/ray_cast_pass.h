#pragma once
// Pass "ray-cast": traces a buffer of rays (gpu::Ray) through the BVH and writes one gpu::RayHit
// each. Shader: shaders/ray_cast.comp. For tests against Embree and the ray benchmark.
#include <string>

#include "graph/render_graph.h"
#include "passes/scene_buffers.h"
#include "shared/bvh.h"

namespace sgb::passes {


enum class RayQuery { Closest, Any };

struct RayCastParams {
  uint32_t ray_count = 0;
  RayQuery query = RayQuery::Closest;
  uint32_t ignore_triangle = SGB_BVH_INVALID;
};

// Returns "ray-hits" (ray_count * 16 bytes).
graph::BufferHandle add_ray_cast_pass(graph::Graph& graph, const BvhBuffers& bvh, graph::BufferHandle rays,
                                      const RayCastParams& params);

}  // namespace sgb::passes
