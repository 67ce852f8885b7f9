#include "passes/gbuffer_pass.h"

#include <cmath>

#include "graph/graph_executor.h"
#include "passes/env_background_pass.h"
#include "shared/gbuffer.h"

namespace sgb::passes {

using namespace graph;

GBufferOutputs add_gbuffer_pass(Graph& g, const GBufferInputs& in, const GBufferParams& p) {
  gpu::GBufferParams push{};
  push.camera = camera_ray_basis(p.camera, p.width, p.height);
  push.env = environment_lookup(in.env_width, in.env_height, p.env_rotation_deg, p.env_intensity);
  push.width = p.width;
  push.height = p.height;
  push.triangle_count = in.scene.triangle_count;

  GBufferOutputs out;
  g.add_pass("gbuffer", [&](PassBuilder& b) {
    b.read(in.scene.bvh.nodes, Access::SampledRead);
    b.read(in.scene.bvh.triangles, Access::SampledRead);
    BufferHandle vertices = b.read(in.scene.vertices);
    BufferHandle triangles = b.read(in.scene.triangles);
    BufferHandle materials = b.read(in.scene.materials);
    BufferHandle env = b.read(in.env_texels);
    out.gbuffer = b.write(b.create("gbuffer", BufferDesc{uint64_t(p.width) * p.height * sizeof(gpu::GBufferTexel), false}));
    out.radiance = b.write(b.create("radiance", ImageDesc{p.width, p.height, ImageFormat::RGBA32F}));
    return [=, gbuffer = out.gbuffer, radiance = out.radiance, nodes = in.scene.bvh.node_texels,
            tris = in.scene.bvh.triangle_texels](PassContext& ctx) {
      static const vk::BindingDecl bindings[] = {
          {SGB_GBUFFER_BINDING_NODES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_GBUFFER_BINDING_TRIANGLES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_GBUFFER_BINDING_VERTICES, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_GBUFFER_BINDING_INDICES, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_GBUFFER_BINDING_MATERIALS, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_GBUFFER_BINDING_ENV, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_GBUFFER_BINDING_OUT, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_GBUFFER_BINDING_RADIANCE, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
      };
      vk::ComputePipeline& pipeline = ctx.pipeline("gbuffer", bindings, sizeof(gpu::GBufferParams));
      ctx.bind(pipeline, vk::DescriptorWriter()
                             .uniform_texel_buffer(SGB_GBUFFER_BINDING_NODES, nodes)
                             .uniform_texel_buffer(SGB_GBUFFER_BINDING_TRIANGLES, tris)
                             .storage_buffer(SGB_GBUFFER_BINDING_VERTICES, ctx.buffer(vertices))
                             .storage_buffer(SGB_GBUFFER_BINDING_INDICES, ctx.buffer(triangles))
                             .storage_buffer(SGB_GBUFFER_BINDING_MATERIALS, ctx.buffer(materials))
                             .storage_buffer(SGB_GBUFFER_BINDING_ENV, ctx.buffer(env))
                             .storage_buffer(SGB_GBUFFER_BINDING_OUT, ctx.buffer(gbuffer))
                             .storage_image(SGB_GBUFFER_BINDING_RADIANCE, ctx.view(radiance)));
      ctx.push_constants(pipeline, push);
      ctx.dispatch((push.width + SGB_GBUFFER_GROUP_X - 1) / SGB_GBUFFER_GROUP_X,
                   (push.height + SGB_GBUFFER_GROUP_Y - 1) / SGB_GBUFFER_GROUP_Y);
    };
  });
  return out;
}

}  // namespace sgb::passes
