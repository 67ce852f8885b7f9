#pragma once
// The SG direct-lighting passes (issue 6; layouts and formulas in shaders/shared/sg_direct.h):
//   "vertex-visibility": the baked SSDF per vertex and environment lobe (a table the renderer keeps
//     between frames while the scene, the bake, the lobes and the rotation stay the same);
//   "sun-shadow": the traced lobes' shadow rays (SgDirectParams::traced_count) into a bit mask;
//   "sg-direct": per pixel of the G-buffer, the lobes against the SG BRDF, shadowed by the table,
//     into storage images: diffuse direct radiance, the specular NDF lobe, the specular colour,
//     and the total direct radiance (the background where nothing was hit).
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <glm/glm.hpp>

#include "graph/render_graph.h"
#include "passes/scene_buffers.h"
#include "scene/camera.h"

namespace sgb::passes {

enum class CosineMode : uint32_t { Paper = 0, Accurate = 1 };
const char* to_string(CosineMode mode);

struct VisibilityBuffers {
  graph::BufferHandle mean;          // float[T_v]
  graph::BufferHandle basis;         // float[T_v][N_V]: a texel's N_V values together
  graph::BufferHandle coefficients;  // float[V][N_V]
  uint32_t resolution = 0;           // R_v
  uint32_t terms = 0;                // N_V, at most kMaxVisibilityTerms
  // Uniform texel buffer views (what vertex-visibility reads): mean R32F; basis and coefficients
  // RGBA32F, each texel's (vertex's) N_V values padded to a multiple of 4; the scene's vertices.
  VkBufferView mean_texels = VK_NULL_HANDLE, basis_texels = VK_NULL_HANDLE, coefficient_texels = VK_NULL_HANDLE;
  VkBufferView vertex_texels = VK_NULL_HANDLE;
};

// The most N_V the vertex-visibility shader keeps in registers.
inline constexpr uint32_t kMaxVisibilityTerms = 64;

struct VertexVisibilityParams {
  uint32_t vertex_count = 0;
  uint32_t lobe_count = 0;
  float env_rotation_deg = 0.0f;
  bool lobe_axis = true;  // also the SSDF at each lobe's own axis (read only by specular lobes)
  CosineMode cosine = CosineMode::Accurate;  // of the per-vertex irradiance
};

struct VertexVisibilityOutputs {
  graph::BufferHandle table;       // vec2 per vertex and lobe
  graph::BufferHandle irradiance;  // vec4 per vertex: shadowed diffuse irradiance from all lobes (the indirect fallback's)
};

// Writes `table` (at least vertex_count * lobe_count * 8 bytes) and `irradiance` (vertex_count *
// 16 bytes) and returns their new versions. Throws sgb::InputError for N_V above kMaxVisibilityTerms.
VertexVisibilityOutputs add_vertex_visibility_pass(graph::Graph& graph, graph::BufferHandle vertices, graph::BufferHandle lobes,
                                                   const VisibilityBuffers& visibility, graph::BufferHandle table,
                                                   graph::BufferHandle irradiance, const VertexVisibilityParams& params);

struct SgDirectInputs {
  SceneBuffers scene;
  graph::BufferHandle lobes;   // gpu::SgLightLobe[lobe_count]
  graph::BufferHandle table;   // from add_vertex_visibility_pass (any 16-byte buffer when !shadows: not read)
  VkBufferView table_texels = VK_NULL_HANDLE;  // RG32F uniform texel view of `table` (what sg-direct reads)
  graph::ImageHandle position, normal, geometric, barycentrics, background;  // the G-buffer pass's
  graph::BufferHandle cosine_lut;                   // the lobes' accurate cosine, tabulated (shared/sg_direct.h)
  VkBufferView cosine_lut_texels = VK_NULL_HANDLE;  // its RG32F uniform texel view
};

struct SgDirectParams {
  Camera camera;
  uint32_t width = 0, height = 0;
  uint32_t lobe_count = 0;
  float env_rotation_deg = 0.0f;
  float env_intensity = 1.0f;
  CosineMode cosine = CosineMode::Accurate;
  bool specular = true;
  bool shadows = true;   // `table` holds the bake's SSDF; false: every lobe unshadowed
  // The lobes ordered by sharpness, sharpest first (FrameRenderer::set_light_lobes): the first
  // traced_count (at most 32) are shadowed by a ray per pixel (BVH), those before sharp_end have sharpness >=
  // SGB_BROAD_LOBE_SHARPNESS, the rest are broad.
  uint32_t traced_count = 0;
  uint32_t sharp_end = 0;
  bool lookup = false;  // also write the indirect gather's lookup image (SgDirectOutputs::lookup)
  bool layers = true;   // write diffuse, spec_lobe and spec_color (AOVs, the glossy gather); false: 1x1 stand-ins
  // The screen tiles the scene's geometry may cover (geometry_tile_rect, passes/screen_tiles.h):
  // the pass shades those and gives the others the background's outputs from a variant that reads
  // one image (41% of the paper scene's tiles at 512x512 see only sky). None: every tile.
  std::optional<glm::uvec4> geometry_tiles;
  std::string name_suffix;  // appended to the passes' and resources' names ("-aa": the antialiasing stack)
};

struct SgDirectOutputs {
  // diffuse, spec_lobe, spec_color: 1x1 stand-ins unless SgDirectParams::layers.
  graph::ImageHandle diffuse;     // rgb diffuse direct radiance, a: 1 on geometry
  graph::ImageHandle spec_lobe;   // xyz NDF lobe axis (shading normal), w: sharpness 2 / alpha^2 (0 without specular)
  graph::ImageHandle spec_color;  // rgb F0, a: NDF lobe amplitude 1 / (pi alpha^2)
  graph::ImageHandle total;       // total direct radiance, the background where nothing was hit
  graph::ImageHandle lookup;      // with SgDirectParams::lookup: rgba32ui, what the indirect gather reads at a
                                  // hit pixel in one texel (layout: shared/sg_direct.h); else invalid
};

SgDirectOutputs add_sg_direct_pass(graph::Graph& graph, const SgDirectInputs& in, const SgDirectParams& params);

}  // namespace sgb::passes
