#include "passes/env_background_pass.h"

#include <cmath>

#include "graph/graph_executor.h"
#include "shared/env_background.h"

namespace sgb::passes {

using namespace graph;

EnvBackgroundOutputs add_env_background_pass(Graph& g, const EnvBackgroundInputs& in, const EnvBackgroundParams& p) {
  const CameraFrame frame = camera_frame(p.camera);
  const float aspect = float(p.width) / float(p.height);
  gpu::EnvBackgroundParams push{};
  push.right = gpu::vec4(frame.right * frame.tan_half_fov * aspect, 0.0f);
  push.up = gpu::vec4(frame.up * frame.tan_half_fov, 0.0f);
  push.forward = gpu::vec4(frame.forward, 0.0f);
  push.width = p.width;
  push.height = p.height;
  push.env_width = in.env_width;
  push.env_height = in.env_height;
  const float a = p.env_rotation_deg * float(M_PI / 180.0);
  push.env_rotation_cos = std::cos(a);
  push.env_rotation_sin = std::sin(a);
  push.env_intensity = p.env_intensity;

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
