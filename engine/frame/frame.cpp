#include "frame/frame.h"

#include <fmt/format.h>

#include <cstring>

#include "passes/copy_passes.h"
#include "passes/env_background_pass.h"
#include "passes/tonemap_pass.h"

namespace sgb {

using namespace graph;

FrameRenderer::FrameRenderer(vk::Context& context, const ExecutorOptions& options)
    : context_(context), allocator_(context), pipelines_(context), executor_(context, allocator_, pipelines_, options) {}

FrameRenderer::~FrameRenderer() = default;

void FrameRenderer::set_environment(const EnvironmentMap& map) {
  const ImageF& img = map.radiance;
  if (img.channels != 3 || img.width == 0 || img.height == 0)
    throw Error(fmt::format("environment map {}: expected RGB texels, got {}x{}x{}", map.path, img.width, img.height, img.channels));
  const VkDeviceSize bytes = VkDeviceSize(img.texels.size()) * sizeof(float);
  const VkDeviceSize max_range = context_.properties().limits.maxStorageBufferRange;
  if (bytes > max_range)
    throw InputError(fmt::format("environment map {} ({}x{}) needs {:.1f} MiB, more than one storage buffer binding allows on "
                                 "{} ({:.1f} MiB); use a smaller map",
                                 map.path, img.width, img.height, double(bytes) / (1 << 20), context_.device_info().name,
                                 double(max_range) / (1 << 20)));
  vk::Buffer staging(context_, allocator_, bytes, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, vk::MemoryUsage::Upload, "env-staging");
  std::memcpy(staging.mapped(), img.texels.data(), bytes);
  env_texels_ = vk::Buffer(context_, allocator_, bytes, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT,
                           vk::MemoryUsage::DeviceLocal, "env-texels");
  env_physical_ = ImportedPhysical{&env_texels_, nullptr, Access::None};
  env_width_ = img.width;
  env_height_ = img.height;

  ImportedPhysical staging_physical{&staging, nullptr, Access::HostWrite};
  Graph g;
  BufferHandle src = g.import("env-staging", BufferDesc{bytes, true}, &staging_physical, Access::HostWrite);
  BufferHandle dst = g.import("env-texels", BufferDesc{bytes, false}, &env_physical_, Access::None);
  dst = passes::add_upload_pass(g, "upload-environment", src, dst);
  g.export_resource(dst, Access::StorageRead);
  executor_.execute(g);
}

FrameResult FrameRenderer::render(const FrameSettings& s) {
  if (!env_texels_.valid()) throw Error("FrameRenderer::render: no environment map; call set_environment first");
  Graph g;
  BufferHandle texels = g.import("env-texels", BufferDesc{env_texels_.size_bytes(), false}, &env_physical_, env_physical_.last_access);

  passes::EnvBackgroundOutputs background = passes::add_env_background_pass(
      g, {texels, env_width_, env_height_}, {s.camera, s.width, s.height, s.env_rotation_deg, s.env_intensity});
  // The preview is always declared; when nobody reads it back the graph culls it.
  passes::TonemapOutputs preview = passes::add_tonemap_pass(g, background.radiance, s.exposure_ev);

  BufferHandle radiance_readback, preview_readback;
  if (s.read_radiance) radiance_readback = passes::add_image_readback_pass(g, "readback-radiance", background.radiance);
  if (s.read_preview) preview_readback = passes::add_image_readback_pass(g, "readback-preview", preview.preview);

  FrameResult result;
  result.report = executor_.execute(g);
  if (s.dump_graph) {
    result.graph_dump = g.dump_text();
    result.graph_dot = g.dump_graphviz();
  }
  if (s.read_radiance) {
    ImageF img(s.width, s.height, 4);
    std::memcpy(img.texels.data(), executor_.mapped(g, radiance_readback), img.texels.size() * sizeof(float));
    result.radiance = std::move(img);
  }
  if (s.read_preview) {
    std::vector<uint8_t> bytes(size_t(s.width) * s.height * 4);
    std::memcpy(bytes.data(), executor_.mapped(g, preview_readback), bytes.size());
    result.preview_rgba8 = std::move(bytes);
  }
  return result;
}

}  // namespace sgb
