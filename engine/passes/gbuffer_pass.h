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
  glm::vec2 pixel_offset{0.0f};   // every ray's sub-pixel offset from its pixel's centre (antialiasing)
  bool background = true;         // false: misses get radiance 0 and alpha 0 (render --no-background)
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

// "gbuffer-aa": the antialiasing sub-samples first_sample .. first_sample + layers - 1 of the
// pixels in `list` (aa-scatter's, passes/antialias_pass.h), stacked (shared/antialias.h): images of
// params.width x layers * aa_layer_pitch(height), entry e at (e mod width, e / width) of each
// layer; the slots past the list's end are marked skipped. Sub-sample i's offset is centred_pixel_sample(pattern_first +
// (pattern_rotation + i) mod samples, samples) - 0.5 (core/pixel_samples.h).
// params.pixel_offset is not used.
struct GBufferAaParams {
  uint32_t first_sample = 1;  // the stack's layer 0 holds this sub-sample
  uint32_t layers = 1;
  uint32_t samples = 2;         // S, the pattern's block
  uint32_t pattern_first = 0;   // the block's first point
  uint32_t pattern_rotation = 0;  // the base sample's place in the block
};
GBufferOutputs add_gbuffer_aa_pass(graph::Graph& graph, const GBufferInputs& in, const GBufferParams& params,
                                   graph::ImageHandle list, const GBufferAaParams& aa, uint64_t heap_bytes);

}  // namespace sgb::passes
