#pragma once
// Pass "tonemap-preview": exposure and the sRGB curve into an RGBA8 image for people.
// Shader: shaders/tonemap_preview.comp; layout: shaders/shared/tonemap_preview.h.
#include "graph/render_graph.h"

namespace sgb::passes {

struct TonemapOutputs {
  graph::ImageHandle preview;  // "preview-srgb8", RGBA8 (sRGB-encoded values in a UNORM image)
};

TonemapOutputs add_tonemap_pass(graph::Graph& graph, graph::ImageHandle radiance, float exposure_ev);

}  // namespace sgb::passes
