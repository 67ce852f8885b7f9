#include "frame/frame.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <bit>
#include <cstring>

#include "passes/copy_passes.h"
#include "core/error.h"
#include "core/log.h"
#include "passes/env_background_pass.h"
#include "passes/gbuffer_pass.h"
#include "passes/persistent_buffer.h"
#include "shared/gbuffer.h"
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
  try {
    env_texels_ = passes::PersistentBuffer::upload(executor_, "env-texels", img.texels.data(), img.texels.size() * sizeof(float));
  } catch (const InputError& e) {
    throw InputError(fmt::format("environment map {} ({}x{}): {}", map.path, img.width, img.height, e.what()));
  }
  env_width_ = img.width;
  env_height_ = img.height;
}

const std::vector<std::string>& aov_channel_names() {
  static const std::vector<std::string> names = {"P.X",      "P.Y",      "P.Z",      "N.X",         "N.Y",
                                                 "N.Z",      "Ng.X",     "Ng.Y",     "Ng.Z",        "Z",
                                                 "albedo.R", "albedo.G", "albedo.B", "triangle_id", "material_id",
                                                 "bary.U",   "bary.V"};
  return names;
}

uint32_t aov_channel(std::string_view name) {
  const auto& names = aov_channel_names();
  const auto it = std::find(names.begin(), names.end(), name);
  if (it == names.end()) throw Error(fmt::format("'{}' is not an AOV channel; expected one of {}", name, fmt::join(names, ", ")));
  return uint32_t(it - names.begin());
}

void FrameRenderer::set_scene(const Scene& scene, const BvhBuildOptions& bvh_options) {
  scene_.reset();
  if (scene.triangles.empty()) return;
  const Bvh bvh = build_bvh(scene.positions, scene.triangles, bvh_options);
  bvh_stats_ = bvh.stats;
  log_info(fmt::format("BVH of {}: {} triangles, {} nodes, {} leaves, depth {}, SAH cost {:.2f}, built in {:.1f} ms",
                       scene.source, scene.triangles.size(), bvh.stats.node_count, bvh.stats.leaf_count, bvh.stats.max_depth,
                       bvh.stats.sah_cost, bvh.stats.build_ms));
  scene_ = std::make_unique<DeviceScene>(executor_, scene, bvh);
  base_colors_.clear();
  for (const Material& m : scene.materials) base_colors_.push_back(m.base_color);
}

FrameResult FrameRenderer::render(const FrameSettings& s) {
  if (!env_texels_) throw Error("FrameRenderer::render: no environment map; call set_environment first");
  if (s.read_aovs && !scene_) throw Error("FrameRenderer::render: AOVs requested without a scene; call set_scene first");
  Graph g;
  BufferHandle texels = env_texels_->import(g);

  ImageHandle radiance;
  passes::GBufferOutputs primary;
  if (scene_) {
    primary = passes::add_gbuffer_pass(g, {scene_->import(g), texels, env_width_, env_height_},
                                       {s.camera, s.width, s.height, s.env_rotation_deg, s.env_intensity},
                                       context_.largest_device_local_heap_bytes());
    radiance = primary.radiance;
  } else {
    radiance = passes::add_env_background_pass(g, {texels, env_width_, env_height_},
                                               {s.camera, s.width, s.height, s.env_rotation_deg, s.env_intensity})
                   .radiance;
  }
  // The preview is always declared; when nobody reads it back the graph culls it.
  passes::TonemapOutputs preview = passes::add_tonemap_pass(g, radiance, s.exposure_ev);

  BufferHandle radiance_readback, preview_readback;
  BufferHandle gbuffer_readback[4];
  if (s.read_radiance) radiance_readback = passes::add_image_readback_pass(g, "readback-radiance", radiance);
  if (s.read_preview) preview_readback = passes::add_image_readback_pass(g, "readback-preview", preview.preview);
  if (s.read_aovs) {
    gbuffer_readback[0] = passes::add_image_readback_pass(g, "readback-gbuffer-position", primary.position);
    gbuffer_readback[1] = passes::add_image_readback_pass(g, "readback-gbuffer-normal", primary.normal);
    gbuffer_readback[2] = passes::add_image_readback_pass(g, "readback-gbuffer-geometric", primary.geometric);
    gbuffer_readback[3] = passes::add_image_readback_pass(g, "readback-gbuffer-barycentrics", primary.barycentrics);
  }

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
  if (s.read_aovs) {
    const glm::vec4* attribute[4];
    for (int a = 0; a < 4; ++a) attribute[a] = static_cast<const glm::vec4*>(executor_.mapped(g, gbuffer_readback[a]));
    ImageF aovs(s.width, s.height, uint32_t(aov_channel_names().size()));
    for (uint32_t y = 0; y < s.height; ++y)
      for (uint32_t x = 0; x < s.width; ++x) {
        const size_t i = size_t(y) * s.width + x;
        const glm::vec4 p = attribute[0][i], n = attribute[1][i], ng = attribute[2][i], bary = attribute[3][i];
        const uint32_t triangle = std::bit_cast<uint32_t>(ng.w);
        const uint32_t material = std::bit_cast<uint32_t>(n.w);
        const bool hit = triangle != SGB_BVH_INVALID;
        const glm::vec3 albedo = hit && material < base_colors_.size() ? base_colors_[material] : glm::vec3(0.0f);
        const float values[] = {p.x,      p.y,      p.z,      n.x,      n.y,
                                n.z,      ng.x,     ng.y,     ng.z,     p.w,
                                albedo.r, albedo.g, albedo.b, hit ? float(triangle) : -1.0f, hit ? float(material) : -1.0f,
                                bary.x,   bary.y};
        for (uint32_t c = 0; c < aovs.channels; ++c) aovs.at(x, y, c) = values[c];
      }
    result.aovs = std::move(aovs);
  }
  return result;
}

}  // namespace sgb
