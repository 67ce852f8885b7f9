#include "passes/gbuffer_pass.h"

#include <fmt/format.h>

#include <cmath>

#include "core/error.h"

#include "graph/graph_executor.h"
#include "passes/env_background_pass.h"
#include "shared/gbuffer.h"
#include "passes/antialias_pass.h"

#include <iterator>
#include <span>
#include <string>

namespace sgb::passes {

using namespace graph;

// Five RGBA32F images (radiance and the four attributes), 80 bytes a pixel.
constexpr uint64_t kBytesPerPixel = 5 * SGB_GBUFFER_ATTRIBUTE_BYTES;

uint64_t gbuffer_max_pixels(uint64_t heap_bytes) { return heap_bytes / 4 / kBytesPerPixel; }

namespace {

// Both variants: `height` rows of images (the screen's, or the stack's), `list` (aa-scatter's) bound for gbuffer-aa.
GBufferOutputs add_pass(Graph& g, const char* name, const GBufferInputs& in, const GBufferParams& p, uint32_t height,
                        const gpu::GBufferParams& push, ImageHandle list_in, uint64_t heap_bytes) {
  const uint64_t pixels = uint64_t(p.width) * height;
  if (pixels > gbuffer_max_pixels(heap_bytes))
    throw InputError(fmt::format("image {}x{} ({} pixels{}) is too large for the G-buffer on this device: it needs {:.0f} MiB, "
                                 "more than a quarter of the {:.0f} MiB device memory heap (at most {} pixels); render a "
                                 "smaller image{}",
                                 p.width, p.height, pixels, list_in.valid() ? " in the antialiasing stack" : "",
                                 double(pixels * kBytesPerPixel) / (1 << 20), double(heap_bytes) / (1 << 20),
                                 gbuffer_max_pixels(heap_bytes), list_in.valid() ? " or give fewer --pixel-samples" : ""));
  const std::string sfx = list_in.valid() ? "-aa" : "";
  GBufferOutputs out;
  g.add_pass(name, [&](PassBuilder& b) {
    b.read(in.scene.bvh.nodes, Access::SampledRead);
    b.read(in.scene.bvh.triangles, Access::SampledRead);
    b.read(in.scene.vertices, Access::SampledRead);
    b.read(in.scene.triangles, Access::SampledRead);
    BufferHandle env = b.read(in.env_texels);
    const ImageHandle list = list_in.valid() ? b.read(list_in) : ImageHandle{};
    const ImageDesc attribute{p.width, height, ImageFormat::RGBA32F};
    out.position = b.write(b.create("gbuffer-position" + sfx, attribute));
    out.normal = b.write(b.create("gbuffer-normal" + sfx, attribute));
    out.geometric = b.write(b.create("gbuffer-geometric" + sfx, attribute));
    out.barycentrics = b.write(b.create("gbuffer-barycentrics" + sfx, attribute));
    out.radiance = b.write(b.create("radiance" + sfx, attribute));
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
          {SGB_GBUFFER_BINDING_AA_LIST, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
      };
      const bool aa = list.valid();
      // The plain variant declares no list image: its layout leaves the last binding out.
      vk::ComputePipeline& pipeline = ctx.pipeline(aa ? "gbuffer_aa" : "gbuffer",
                                                   std::span(bindings, aa ? std::size(bindings) : std::size(bindings) - 1),
                                                   sizeof(gpu::GBufferParams));
      vk::DescriptorWriter writer;
      writer.uniform_texel_buffer(SGB_GBUFFER_BINDING_NODES, nodes)
          .uniform_texel_buffer(SGB_GBUFFER_BINDING_TRIANGLES, tris)
          .uniform_texel_buffer(SGB_GBUFFER_BINDING_VERTICES, scene.vertex_texels)
          .uniform_texel_buffer(SGB_GBUFFER_BINDING_INDICES, scene.triangle_texels)
          .storage_buffer(SGB_GBUFFER_BINDING_ENV, ctx.buffer(env))
          .storage_image(SGB_GBUFFER_BINDING_RADIANCE, ctx.view(radiance))
          .storage_image(SGB_GBUFFER_BINDING_POSITION, ctx.view(position))
          .storage_image(SGB_GBUFFER_BINDING_NORMAL, ctx.view(normal))
          .storage_image(SGB_GBUFFER_BINDING_GEOMETRIC, ctx.view(geometric))
          .storage_image(SGB_GBUFFER_BINDING_BARY, ctx.view(bary));
      if (aa) writer.storage_image(SGB_GBUFFER_BINDING_AA_LIST, ctx.view(list));
      ctx.bind(pipeline, writer);
      ctx.push_constants(pipeline, push);
      ctx.dispatch((push.width + SGB_GBUFFER_GROUP_X - 1) / SGB_GBUFFER_GROUP_X,
                   (push.height + SGB_GBUFFER_GROUP_Y - 1) / SGB_GBUFFER_GROUP_Y);
    };
  });
  return out;
}

gpu::GBufferParams gbuffer_push(const GBufferInputs& in, const GBufferParams& p, glm::vec2 offset) {
  gpu::GBufferParams push{};
  push.camera = camera_ray_basis(p.camera, p.width, p.height, offset);
  push.env = environment_lookup(in.env_width, in.env_height, p.env_rotation_deg, p.env_intensity);
  push.width = p.width;
  push.height = p.height;
  push.screen_height = p.height;
  push.triangle_count = in.scene.triangle_count;
  push.flags = p.background ? 0u : SGB_GBUFFER_FLAG_NO_BACKGROUND;
  return push;
}

}  // namespace

GBufferOutputs add_gbuffer_pass(Graph& g, const GBufferInputs& in, const GBufferParams& p, uint64_t heap_bytes) {
  return add_pass(g, "gbuffer", in, p, p.height, gbuffer_push(in, p, p.pixel_offset), ImageHandle{}, heap_bytes);
}

GBufferOutputs add_gbuffer_aa_pass(Graph& g, const GBufferInputs& in, const GBufferParams& p, ImageHandle list,
                                   const GBufferAaParams& aa, uint64_t heap_bytes) {
  if (aa.layers == 0 || aa.first_sample == 0 || aa.samples > 255 || aa.first_sample + aa.layers > aa.samples ||
      aa.pattern_rotation >= aa.samples)
    throw Error(fmt::format("gbuffer-aa: sub-samples {} + {} of {} (rotation {}) are out of range", aa.first_sample,
                            aa.layers, aa.samples, aa.pattern_rotation));
  gpu::GBufferParams push = gbuffer_push(in, p, glm::vec2(0.0f));
  const uint32_t height = aa.layers * aa_layer_pitch(p.height);
  push.height = height;
  push.aa_first = aa.pattern_first;
  push.flags |= ((aa.pattern_rotation + aa.first_sample) << SGB_GBUFFER_FLAG_AA_ROTATION_SHIFT) |
                (aa.samples << SGB_GBUFFER_FLAG_AA_SAMPLES_SHIFT);
  return add_pass(g, "gbuffer-aa", in, p, height, push, list, heap_bytes);
}

}  // namespace sgb::passes
