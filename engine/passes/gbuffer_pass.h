#pragma once
// Pass "gbuffer": primary visibility through the BVH (shaders/gbuffer.comp, layout
// shaders/shared/gbuffer.h). Writes "gbuffer" (one GBufferTexel per pixel, row-major) and
// "radiance" (RGBA32F: the environment where nothing is hit, 0 where geometry is, alpha 1).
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
  graph::BufferHandle gbuffer;  // width * height * sizeof(gpu::GBufferTexel)
  graph::ImageHandle radiance;
};

GBufferOutputs add_gbuffer_pass(graph::Graph& graph, const GBufferInputs& in, const GBufferParams& params);

}  // namespace sgb::passes
