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
  // Stack entries the traversal keeps in registers, 1 to SGB_BVH_REGISTER_ENTRIES; a ray that
  // needs more is traced again with the full stack. Lowered only by tests, to exercise that path.
  uint32_t register_stack_entries = SGB_BVH_REGISTER_ENTRIES;
  // The traversal's first steps down to the ray's origin in a loop of their own (lib/bvh.glsl,
  // sgb_bvh_descend), as the bake's rays are traced; the hits are the same either way.
  bool descend_to_origin = false;
};

// Returns "ray-hits" (ray_count * 16 bytes).
graph::BufferHandle add_ray_cast_pass(graph::Graph& graph, const BvhBuffers& bvh, graph::BufferHandle rays,
                                      const RayCastParams& params);

}  // namespace sgb::passes
