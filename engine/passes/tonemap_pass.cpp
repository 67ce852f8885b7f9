#include "passes/tonemap_pass.h"

#include <cmath>

#include "graph/graph_executor.h"
#include "shared/tonemap_preview.h"

namespace sgb::passes {

using namespace graph;

TonemapOutputs add_tonemap_pass(Graph& g, ImageHandle radiance, float exposure_ev) {
  const ImageDesc desc = g.resources().at(radiance.index).image;
  gpu::TonemapParams push{};
  push.width = desc.width;
  push.height = desc.height;
  push.exposure_scale = std::exp2(exposure_ev);
  TonemapOutputs out;
  g.add_pass("tonemap-preview", [&](PassBuilder& b) {
    ImageHandle in = b.read(radiance, Access::StorageRead);
    out.preview = b.write(b.create("preview-srgb8", ImageDesc{desc.width, desc.height, ImageFormat::RGBA8}));
    return [=, preview = out.preview](PassContext& ctx) {
      static const vk::BindingDecl bindings[] = {
          {SGB_TONEMAP_BINDING_INPUT, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_TONEMAP_BINDING_OUTPUT, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
      };
      vk::ComputePipeline& pipeline = ctx.pipeline("tonemap_preview", bindings, sizeof(gpu::TonemapParams));
      ctx.bind(pipeline, vk::DescriptorWriter()
                             .storage_image(SGB_TONEMAP_BINDING_INPUT, ctx.view(in))
                             .storage_image(SGB_TONEMAP_BINDING_OUTPUT, ctx.view(preview)));
      ctx.push_constants(pipeline, push);
      ctx.dispatch((push.width + SGB_TONEMAP_GROUP_X - 1) / SGB_TONEMAP_GROUP_X,
                   (push.height + SGB_TONEMAP_GROUP_Y - 1) / SGB_TONEMAP_GROUP_Y);
    };
  });
  return out;
}

}  // namespace sgb::passes
