#include "passes/gbuffer_pass.h"

#include <fmt/format.h>

#include <cmath>

#include "core/error.h"

#include "graph/graph_executor.h"
#include "passes/env_background_pass.h"
#include "shared/gbuffer.h"

namespace sgb::passes {

using namespace graph;

// Five RGBA32F images (radiance and the four attributes), 80 bytes a pixel.
constexpr uint64_t kBytesPerPixel = 5 * SGB_GBUFFER_ATTRIBUTE_BYTES;

uint64_t gbuffer_max_pixels(uint64_t heap_bytes) { return heap_bytes / 4 / kBytesPerPixel; }

GBufferOutputs add_gbuffer_pass(Graph& g, const GBufferInputs& in, const GBufferParams& p, uint64_t heap_bytes) {
  const uint64_t pixels = uint64_t(p.width) * p.height;
  if (pixels > gbuffer_max_pixels(heap_bytes))
    throw InputError(fmt::format("image {}x{} ({} pixels) is too large for the G-buffer on this device: it needs {:.0f} MiB, "
                                 "more than a quarter of the {:.0f} MiB device memory heap (at most {} pixels); render a "
                                 "smaller image",
                                 p.width, p.height, pixels, double(pixels * kBytesPerPixel) / (1 << 20),
                                 double(heap_bytes) / (1 << 20), gbuffer_max_pixels(heap_bytes)));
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
    b.read(in.scene.vertices, Access::SampledRead);
    b.read(in.scene.triangles, Access::SampledRead);
    BufferHandle env = b.read(in.env_texels);
    const ImageDesc attribute{p.width, p.height, ImageFormat::RGBA32F};
    out.position = b.write(b.create("gbuffer-position", attribute));
    out.normal = b.write(b.create("gbuffer-normal", attribute));
    out.geometric = b.write(b.create("gbuffer-geometric", attribute));
    out.barycentrics = b.write(b.create("gbuffer-barycentrics", attribute));
    out.radiance = b.write(b.create("radiance", ImageDesc{p.width, p.height, ImageFormat::RGBA32F}));
    return [=, position = out.position, normal = out.normal, geometric = out.geometric, bary = out.barycentrics,
            radiance = out.radiance, nodes = in.scene.bvh.node_texels,
            tris = in.scene.bvh.triangle_texels, scene = in.scene](PassContext& ctx) {
      static const vk::BindingDecl bindings[] = {
          {SGB_GBUFFER_BINDING_NODES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_GBUFFER_BINDING_TRIANGLES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_GBUFFER_BINDING_VERTICES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_GBUFFER_BINDING_INDICES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_GBUFFER_BINDING_ENV, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_GBUFFER_BINDING_RADIANCE, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_GBUFFER_BINDING_POSITION, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_GBUFFER_BINDING_NORMAL, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_GBUFFER_BINDING_GEOMETRIC, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_GBUFFER_BINDING_BARY, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
      };
      vk::ComputePipeline& pipeline = ctx.pipeline("gbuffer", bindings, sizeof(gpu::GBufferParams));
      ctx.bind(pipeline, vk::DescriptorWriter()
                             .uniform_texel_buffer(SGB_GBUFFER_BINDING_NODES, nodes)
                             .uniform_texel_buffer(SGB_GBUFFER_BINDING_TRIANGLES, tris)
                             .uniform_texel_buffer(SGB_GBUFFER_BINDING_VERTICES, scene.vertex_texels)
                             .uniform_texel_buffer(SGB_GBUFFER_BINDING_INDICES, scene.triangle_texels)
                             .storage_buffer(SGB_GBUFFER_BINDING_ENV, ctx.buffer(env))
                             .storage_image(SGB_GBUFFER_BINDING_RADIANCE, ctx.view(radiance))
                             .storage_image(SGB_GBUFFER_BINDING_POSITION, ctx.view(position))
                             .storage_image(SGB_GBUFFER_BINDING_NORMAL, ctx.view(normal))
                             .storage_image(SGB_GBUFFER_BINDING_GEOMETRIC, ctx.view(geometric))
                             .storage_image(SGB_GBUFFER_BINDING_BARY, ctx.view(bary)));
      ctx.push_constants(pipeline, push);
      ctx.dispatch((push.width + SGB_GBUFFER_GROUP_X - 1) / SGB_GBUFFER_GROUP_X,
                   (push.height + SGB_GBUFFER_GROUP_Y - 1) / SGB_GBUFFER_GROUP_Y);
    };
  });
  return out;
}

}  // namespace sgb::passes
