#pragma once
// Antialiasing (issue 24; layouts and the method in shaders/shared/antialias.h): "aa-classify"
// decides per pixel how many sub-samples it gets (and lists those that get S, compacted: aa-scan,
// aa-scatter), "aa-accumulate" averages a pixel's
// sub-samples (box filter). The sub-samples themselves are the frame's passes run over a stack of
// layers (gbuffer-aa, then sun-shadow, sg-direct and the gather with the suffix "-aa"), put
// together by FrameRenderer::render.
#include <cstdint>
#include <string>

#include "graph/render_graph.h"

namespace sgb::passes {

// Rows per layer of the stack: the screen's height padded to whole tiles.
inline constexpr uint32_t aa_layer_pitch(uint32_t height) { return (height + 7u) / 8u * 8u; }

struct AaClassifyInputs {
  graph::ImageHandle position, normal, geometric;  // the base frame's G-buffer
  graph::ImageHandle direct;                       // its direct radiance, background included
};

struct AaClassifyParams {
  uint32_t width = 0, height = 0;
  uint32_t samples = 4;    // S: what a pixel that needs it gets
  bool uniform = false;    // every pixel gets S (--aa uniform)
  // What counts as a difference between neighbours (shared/antialias.h AaClassifyParams).
  float normal_cos = 0.95f;
  float plane_distance = 0.02f;
  float contrast = 0.75f;
};

// Which pixels get S sub-samples, and where their sub-samples go in the stack (shared/antialias.h).
struct AaPlan {
  graph::ImageHandle pixels;   // R32UI width x height: count (bits 0-7) and rank in the tile (bits 8-15)
  graph::ImageHandle offsets;  // R32UI tiles_x x (tiles_y + 1): the tiles' first list entries and the total
  graph::ImageHandle list;     // R32UI width x aa_layer_pitch(height): the listed pixels, compacted
};

// aa-classify, aa-scan and aa-scatter.
AaPlan add_aa_classify_pass(graph::Graph& graph, const AaClassifyInputs& in, const AaClassifyParams& params);

struct AaAccumulateOutputs {
  graph::ImageHandle radiance;  // the sum so far, or (last) the mean: RGBA32F width x height
  graph::ImageHandle count;     // (last) R32F: the pixel's sub-sample count
};

// Adds the stack's layers (sub-samples first_layer + 1 .. first_layer + layers) that each pixel
// got to `sum` (the base frame's radiance, or an earlier batch's sum); `last`: divides by the count.
// `addend` (valid only with `last`): added to the mean with weight `mean_weight` on the mean
// (the base sample's indirect light, reused: mean direct + it, or it alone).
AaAccumulateOutputs add_aa_accumulate_pass(graph::Graph& graph, graph::ImageHandle sum, graph::ImageHandle layers,
                                           const AaPlan& plan, uint32_t width, uint32_t height, uint32_t first_layer,
                                           uint32_t layer_count, bool last, const std::string& name,
                                           graph::ImageHandle addend = {}, float mean_weight = 1.0f);

}  // namespace sgb::passes
