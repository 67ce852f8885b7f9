#pragma once
// Pass "gbuffer": primary visibility through the BVH (shaders/gbuffer.comp, layout
// shaders/shared/gbuffer.h). Writes the G-buffer, one RGBA32F image per attribute
// ("gbuffer-position", "gbuffer-normal", "gbuffer-geometric", "gbuffer-barycentrics"), and
// "radiance" (RGBA32F: the environment where nothing is hit, 0 where geometry is, alpha 1).
// Throws sgb::InputError when the five images would not fit in a quarter of the device's largest
// device-local memory heap.
#include "graph/render_graph.h"
#include "passes/scene_buffers.h"
#include "scene/camera.h"

namespace sgb::passes {

struct GBufferInputs {
  SceneBuffers scene;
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
  graph::ImageHandle position, normal, geometric, barycentrics;
  graph::ImageHandle radiance;
};

// The largest width * height the pass accepts on a device whose largest device-local heap has
// `heap_bytes` (the five images may take a quarter of it).
uint64_t gbuffer_max_pixels(uint64_t heap_bytes);

// `heap_bytes`: the size of the device's largest device-local memory heap.
GBufferOutputs add_gbuffer_pass(graph::Graph& graph, const GBufferInputs& in, const GBufferParams& params, uint64_t heap_bytes);

}  // namespace sgb::passes
