#include "passes/ray_cast_pass.h"

#include <algorithm>

#include "graph/graph_executor.h"
#include "shared/ray_cast.h"

namespace sgb::passes {

using namespace graph;

BufferHandle add_ray_cast_pass(Graph& g, const BvhBuffers& bvh, BufferHandle rays, const RayCastParams& p) {
  gpu::RayCastParams push{};
  push.ray_count = p.ray_count;
  push.mode = p.query == RayQuery::Any ? SGB_RAY_CAST_ANY : SGB_RAY_CAST_CLOSEST;
  push.ignore_triangle = p.ignore_triangle;
  BufferHandle out;
  g.add_pass("ray-cast", [&](PassBuilder& b) {
    b.read(bvh.nodes, Access::SampledRead);
    b.read(bvh.triangles, Access::SampledRead);
    BufferHandle in = b.read(rays);
    out = b.write(b.create("ray-hits", BufferDesc{uint64_t(p.ray_count) * sizeof(gpu::RayHit), false}));
    return [=, hits = out, node_view = bvh.node_texels, triangle_view = bvh.triangle_texels](PassContext& ctx) {
      static const vk::BindingDecl bindings[] = {
          {SGB_RAY_CAST_BINDING_NODES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_RAY_CAST_BINDING_TRIANGLES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_RAY_CAST_BINDING_RAYS, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_RAY_CAST_BINDING_HITS, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
      };
      const uint32_t spec[] = {std::clamp(p.register_stack_entries, 1u, uint32_t(SGB_BVH_REGISTER_ENTRIES)),
                               p.descend_to_origin ? 1u : 0u};
      vk::ComputePipeline& pipeline = ctx.pipeline("ray_cast", bindings, sizeof(gpu::RayCastParams), spec);
      ctx.bind(pipeline, vk::DescriptorWriter()
                             .uniform_texel_buffer(SGB_RAY_CAST_BINDING_NODES, node_view)
                             .uniform_texel_buffer(SGB_RAY_CAST_BINDING_TRIANGLES, triangle_view)
                             .storage_buffer(SGB_RAY_CAST_BINDING_RAYS, ctx.buffer(in))
                             .storage_buffer(SGB_RAY_CAST_BINDING_HITS, ctx.buffer(hits)));
      ctx.push_constants(pipeline, push);
      const uint32_t groups = (push.ray_count + SGB_RAY_CAST_GROUP - 1) / SGB_RAY_CAST_GROUP;
      if (groups == 0) return;
      const uint32_t groups_x = std::min(groups, 32768u);
      ctx.dispatch(groups_x, (groups + groups_x - 1) / groups_x);
    };
  });
  return out;
}

}  // namespace sgb::passes
