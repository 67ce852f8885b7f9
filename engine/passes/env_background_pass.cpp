#include "passes/env_background_pass.h"

#include <cmath>

#include "graph/graph_executor.h"
#include "shared/env_background.h"

namespace sgb::passes {

using namespace graph;

gpu::EnvironmentLookup environment_lookup(uint32_t width, uint32_t height, float rotation_deg, float intensity) {
  const float a = rotation_deg * float(M_PI / 180.0);
  return gpu::EnvironmentLookup{width, height, std::cos(a), std::sin(a), intensity, 0u, 0u, 0u};
}

EnvBackgroundOutputs add_env_background_pass(Graph& g, const EnvBackgroundInputs& in, const EnvBackgroundParams& p) {
  gpu::EnvBackgroundParams push{};
  push.camera = camera_ray_basis(p.camera, p.width, p.height);
  push.env = environment_lookup(in.env_width, in.env_height, p.env_rotation_deg, p.env_intensity);
  push.width = p.width;
  push.height = p.height;

  EnvBackgroundOutputs out;
  g.add_pass("env-background", [&](PassBuilder& b) {
    BufferHandle texels = b.read(in.env_texels, Access::StorageRead);
    out.radiance = b.write(b.create("background-radiance", ImageDesc{p.width, p.height, ImageFormat::RGBA32F}));
    return [=, radiance = out.radiance](PassContext& ctx) {
      static const vk::BindingDecl bindings[] = {
          {SGB_ENV_BACKGROUND_BINDING_OUTPUT, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_ENV_BACKGROUND_BINDING_TEXELS, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
      };
      vk::ComputePipeline& pipeline = ctx.pipeline("env_background", bindings, sizeof(gpu::EnvBackgroundParams));
      ctx.bind(pipeline, vk::DescriptorWriter()
                             .storage_image(SGB_ENV_BACKGROUND_BINDING_OUTPUT, ctx.view(radiance))
                             .storage_buffer(SGB_ENV_BACKGROUND_BINDING_TEXELS, ctx.buffer(texels)));
      ctx.push_constants(pipeline, push);
      ctx.dispatch((push.width + SGB_ENV_BACKGROUND_GROUP_X - 1) / SGB_ENV_BACKGROUND_GROUP_X,
                   (push.height + SGB_ENV_BACKGROUND_GROUP_Y - 1) / SGB_ENV_BACKGROUND_GROUP_Y);
    };
  });
  return out;
}

}  // namespace sgb::passes
