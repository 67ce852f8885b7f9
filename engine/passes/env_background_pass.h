#pragma once
// Pass "env-background": what a perspective camera sees of the environment map, into an
// RGBA32F storage image. Shader: shaders/env_background.comp; layout: shaders/shared/env_background.h.
#include "graph/render_graph.h"
#include "scene/camera.h"
#include "shared/environment.h"

namespace sgb::passes {

struct EnvBackgroundInputs {
  graph::BufferHandle env_texels;  // RGB float texels, row 0 = zenith
  uint32_t env_width = 0;
  uint32_t env_height = 0;
};

struct EnvBackgroundParams {
  Camera camera;
  uint32_t width = 0;
  uint32_t height = 0;
  float env_rotation_deg = 0.0f;  // about +Y
  float env_intensity = 1.0f;
};

struct EnvBackgroundOutputs {
  graph::ImageHandle radiance;  // "background-radiance", RGBA32F, alpha 1
};

// The shaders' view of an environment map of width x height texels, turned by rotation_deg about +Y.
gpu::EnvironmentLookup environment_lookup(uint32_t width, uint32_t height, float rotation_deg, float intensity);

EnvBackgroundOutputs add_env_background_pass(graph::Graph& graph, const EnvBackgroundInputs& in, const EnvBackgroundParams& params);

}  // namespace sgb::passes
