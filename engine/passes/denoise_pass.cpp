#include "passes/denoise_pass.h"

#include <fmt/format.h>

#include "core/error.h"
#include "graph/graph_executor.h"
#include "shared/denoise.h"

namespace sgb::passes {

using namespace graph;

DenoiseOutputs add_indirect_denoise_pass(Graph& g, const DenoiseInputs& in, const DenoiseParams& p) {
  if (p.iterations < 1 || p.iterations > 6)
    throw InputError(fmt::format("denoise: {} iterations; expected 1 to 6 (taps up to 32 pixels apart)", p.iterations));
  ImageHandle source = in.indirect, variance;
  DenoiseOutputs out;
  for (uint32_t k = 1; k <= p.iterations; ++k) {
    const bool first = k == 1, last = k == p.iterations;
    gpu::DenoiseParams push{};
    push.width = p.width;
    push.height = p.height;
    push.step = 1u << (k - 1);
    push.flags = (first ? SGB_DENOISE_FLAG_FIRST : 0u) | (last ? SGB_DENOISE_FLAG_LAST : 0u) |
                 (p.luminance ? SGB_DENOISE_FLAG_LUMINANCE : 0u);
    push.normal_power = p.normal_power;
    push.plane_sigma = p.plane_sigma;
    push.luminance_sigma = p.luminance_sigma;
    const std::string name = fmt::format("indirect-denoise-{}{}", k, p.suffix);
    ImageHandle next, next_variance, combined;
    g.add_pass(name, [&](PassBuilder& b) {
      b.read(in.scene.triangles, Access::SampledRead);
      b.read(in.scene.materials, Access::SampledRead);
      ImageHandle src = b.read(source), position = b.read(in.position), normal = b.read(in.normal),
                  geometric = b.read(in.geometric), direct = b.read(in.direct);
      // The first iteration estimates the variance itself: its input binding gets a 1x1 stand-in it never reads.
      ImageHandle var_in = first ? b.write(b.create(name + "-no-variance", ImageDesc{1, 1, ImageFormat::R32F}))
                                 : b.read(variance);
      next = b.write(b.create(name + "-out", ImageDesc{p.width, p.height, ImageFormat::RGBA32F}));
      next_variance = b.write(b.create(name + "-variance", last ? ImageDesc{1, 1, ImageFormat::R32F}
                                                                 : ImageDesc{p.width, p.height, ImageFormat::R32F}));
      combined = b.write(b.create(name + "-combined", last ? ImageDesc{p.width, p.height, ImageFormat::RGBA32F}
                                                            : ImageDesc{1, 1, ImageFormat::RGBA32F}));
      return [=, o = next, v = next_variance, c = combined, scene = in.scene](PassContext& ctx) {
        static const vk::BindingDecl bindings[] = {
            {SGB_DENOISE_BINDING_SOURCE, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
            {SGB_DENOISE_BINDING_POSITION, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
            {SGB_DENOISE_BINDING_NORMAL, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
            {SGB_DENOISE_BINDING_GEOMETRIC, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
            {SGB_DENOISE_BINDING_TRIANGLES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
            {SGB_DENOISE_BINDING_MATERIALS, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
            {SGB_DENOISE_BINDING_DIRECT, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
            {SGB_DENOISE_BINDING_OUT, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
            {SGB_DENOISE_BINDING_COMBINED, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
            {SGB_DENOISE_BINDING_VARIANCE_IN, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
            {SGB_DENOISE_BINDING_VARIANCE_OUT, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
        };
        vk::ComputePipeline& pipeline = ctx.pipeline("indirect_denoise", bindings, sizeof(gpu::DenoiseParams));
        ctx.bind(pipeline, vk::DescriptorWriter()
                               .storage_image(SGB_DENOISE_BINDING_SOURCE, ctx.view(src))
                               .storage_image(SGB_DENOISE_BINDING_POSITION, ctx.view(position))
                               .storage_image(SGB_DENOISE_BINDING_NORMAL, ctx.view(normal))
                               .storage_image(SGB_DENOISE_BINDING_GEOMETRIC, ctx.view(geometric))
                               .uniform_texel_buffer(SGB_DENOISE_BINDING_TRIANGLES, scene.triangle_texels)
                               .uniform_texel_buffer(SGB_DENOISE_BINDING_MATERIALS, scene.material_texels)
                               .storage_image(SGB_DENOISE_BINDING_DIRECT, ctx.view(direct))
                               .storage_image(SGB_DENOISE_BINDING_OUT, ctx.view(o))
                               .storage_image(SGB_DENOISE_BINDING_COMBINED, ctx.view(c))
                               .storage_image(SGB_DENOISE_BINDING_VARIANCE_IN, ctx.view(var_in))
                               .storage_image(SGB_DENOISE_BINDING_VARIANCE_OUT, ctx.view(v)));
        ctx.push_constants(pipeline, push);
        ctx.dispatch((p.width + SGB_DENOISE_GROUP_X - 1) / SGB_DENOISE_GROUP_X,
                     (p.height + SGB_DENOISE_GROUP_Y - 1) / SGB_DENOISE_GROUP_Y);
      };
    });
    source = next;
    variance = next_variance;
    if (last) {
      out.indirect = next;
      out.combined = combined;
    }
  }
  return out;
}

}  // namespace sgb::passes
