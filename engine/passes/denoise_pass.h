#pragma once
// The indirect light's denoiser (issue 25 item 4; the method in shaders/shared/denoise.h): a few
// a-trous iterations over the gather's indirect light, demodulated by the base colour and guided by
// the base G-buffer's normals and positions (and, optionally, by the luminance with a variance
// estimate), then modulated again and added to the direct light. Single-frame: no history.
#include <cstdint>

#include "graph/render_graph.h"
#include "passes/scene_buffers.h"

namespace sgb::passes {

struct DenoiseInputs {
  SceneBuffers scene;                              // triangles and materials: the base colour
  graph::ImageHandle indirect;                     // the gather's indirect light (a: its share)
  graph::ImageHandle position, normal, geometric;  // the base G-buffer
  graph::ImageHandle direct;                       // the direct radiance (added in the last iteration)
};

struct DenoiseParams {
  uint32_t width = 0, height = 0;
  uint32_t iterations = 3;       // a-trous iterations: taps 1, 2, 4, ... pixels apart (1 .. 6)
  float normal_power = 64.0f;
  float plane_sigma = 0.1f;
  bool luminance = true;         // the variance-guided luminance weight
  float luminance_sigma = 4.0f;
  std::string suffix;            // appended to the passes' names
};

struct DenoiseOutputs {
  graph::ImageHandle indirect;  // rgba32f: the filtered indirect light (a: the gather's)
  graph::ImageHandle combined;  // rgba32f: direct + it
};

// Throws sgb::InputError for iterations outside 1 .. 6.
DenoiseOutputs add_indirect_denoise_pass(graph::Graph& graph, const DenoiseInputs& in, const DenoiseParams& params);

}  // namespace sgb::passes
