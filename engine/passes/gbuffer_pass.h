#pragma once
// Pass "gbuffer": primary visibility through the BVH (shaders/gbuffer.comp, layout
// shaders/shared/gbuffer.h). Writes the G-buffer, one buffer of 16-byte texels per attribute
// ("gbuffer-position", "gbuffer-normal", "gbuffer-geometric", "gbuffer-barycentrics", row-major),
// and "radiance" (RGBA32F: the environment where nothing is hit, 0 where geometry is, alpha 1).
// Throws sgb::InputError when one attribute buffer would exceed the device's storage binding range.
#include "frame/device_scene.h"
#include "graph/render_graph.h"
#include "scene/camera.h"

namespace sgb::passes {

struct GBufferInputs {
  DeviceSceneHandles scene;
  graph::BufferHandle env_texels;  // RGB float texels, row 0 = zenith
  uint32_t env_width = 0;
  uint32_t env_height = 0;
};

struct GBufferParams {
  Camera camera;
  uint32_t width = 0;
  uint32_t height = 0;
  float env_rotation_deg = 0.0f;  // about +Y
  float env_intensity = 1.0f;
};

struct GBufferOutputs {
  graph::BufferHandle position, normal, geometric, barycentrics;  // width * height * 16 bytes each
  graph::ImageHandle radiance;
};

// The largest width * height the pass supports with this storage binding range.
uint64_t gbuffer_max_pixels(uint64_t max_storage_buffer_range);

// `max_storage_buffer_range`: the device's limit (VkPhysicalDeviceLimits::maxStorageBufferRange).
GBufferOutputs add_gbuffer_pass(graph::Graph& graph, const GBufferInputs& in, const GBufferParams& params,
                                uint64_t max_storage_buffer_range);

}  // namespace sgb::passes
