#pragma once
// Pass "ray-cast": traces a buffer of rays (gpu::Ray) through the BVH and writes one gpu::RayHit
// each. Shader: shaders/ray_cast.comp. For tests against Embree and the ray benchmark.
#include <vulkan/vulkan.h>

#include <string>

#include "graph/render_graph.h"
#include "shared/bvh.h"

namespace sgb::passes {

struct BvhBuffers {
  graph::BufferHandle nodes;      // gpu::BvhNode[]
  graph::BufferHandle triangles;  // gpu::BvhTriangle[]
  VkBufferView node_texels = VK_NULL_HANDLE;      // RGBA32F uniform texel buffer views of the same buffers
  VkBufferView triangle_texels = VK_NULL_HANDLE;
};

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
