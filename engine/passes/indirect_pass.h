#pragma once
// The indirect gather pass (issue 7; layout and method in shaders/shared/indirect.h): one-bounce
// indirect light through the bake's PCA distance maps and screen-space lookups, and direct +
// indirect: stratified cosine-weighted (or uniform) sampling, the glossy materials' SG lobe by vMF
// sampling, the fast or the exact variant, screen-space lookups and the object-space fallback. The
// variant is a specialization of the pipeline.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <glm/glm.hpp>

#include "graph/render_graph.h"
#include "passes/scene_buffers.h"
#include "scene/camera.h"

namespace sgb::passes {

struct DistanceMapBuffers {
  graph::BufferHandle rows;          // a texel's basis values and mean (frame/distance_rows.h)
  graph::BufferHandle coefficients;  // half[V][N_D padded to a multiple of 8]
  VkBufferView row_texels = VK_NULL_HANDLE;          // RGBA32UI texel view of rows
  VkBufferView coefficient_texels = VK_NULL_HANDLE;  // RGBA32UI texel view of coefficients
  uint32_t resolution = 0;           // R
  uint32_t terms = 0;                // N_D, at most kMaxDistanceTerms
  float distance_scale = 0.0f;       // the encoding's s
  float miss_below = 0.0f;           // sgb_miss_threshold(s, scene diagonal)
};

inline constexpr uint32_t kMaxDistanceTerms = 64;
// The deferred fallback's queue and slots each fit one storage binding on every device (lavapipe's
// maxStorageBufferRange); larger frames trace their fallback in place.
inline constexpr uint64_t kMaxDeferredBytes = 128ull << 20;

struct IndirectInputs {
  SceneBuffers scene;
  DistanceMapBuffers maps;
  graph::ImageHandle position, normal, geometric, barycentrics;  // the G-buffer pass's
  graph::ImageHandle lookup, direct;  // the SG direct pass's lookup image (SgDirectParams::lookup) and total
  graph::BufferHandle irradiance;  // vertex-visibility's per-vertex irradiance (the fallback's shading)
  // For glossy scenes (IndirectParams::glossy_materials): a glossy hit's specular light is
  // re-evaluated for the direction back to the gathering point from these.
  graph::BufferHandle lobes;                   // gpu::SgLightLobe[SGB_MAX_LIGHT_LOBES], sharpest first
  graph::BufferHandle table;                   // vertex-visibility's table
  VkBufferView table_texels = VK_NULL_HANDLE;  // its RG32F texel view
  graph::ImageHandle spec_lobe, spec_color;    // the SG direct pass's
  // The screen's G-buffer at x_k's pixel, where it is not the pixels' own (the antialiasing stack's
  // gather looks x_k up on the base frame: lookup, spec_lobe and spec_color are then the base's
  // too). Invalid: geometric and barycentrics.
  graph::ImageHandle screen_geometric, screen_barycentrics;
};

struct IndirectParams {
  Camera camera;
  uint32_t width = 0, height = 0;  // the pixels shaded (the antialiasing stack: W x L H_padded)
  uint32_t screen_height = 0;      // the screen the lookups read is width x screen_height (0: height)
  glm::vec2 pixel_offset{0.0f};    // the screen's sub-pixel offset (its G-buffer's camera rays)
  std::string name_suffix;         // appended to the passes' and resources' names ("-aa")
  uint32_t samples = 16;          // N_s
  uint32_t seed = 1;
  float depth_tolerance = 0.3f;   // a screen hit within this fraction of the distance of x_k
  bool fallback = true;           // trace and shade in object space what the screen lacks
  bool trace_all = false;         // every sample's hit from the BVH (the check's variant)
  bool exact = false;             // exact variant (three reconstructions per sample) instead of the fast one
  bool specular_sampling = true;  // glossy materials sample their SG lobe too (false: cosine only, a check)
  bool glossy_materials = true;   // the scene has glossy materials (false compiles their sampling out)
  bool uniform = false;           // uniform hemisphere sampling (the paper's) instead of cosine-weighted
  // With the fallback and N_s <= 32: queue the samples the screen lacks and trace them in their
  // own pass, every lane busy (false: trace them in place, a check and the way for larger N_s).
  bool deferred_fallback = true;
  // The indirect image is read (mode indirect, its AOVs). False, and not deferred: the gather
  // stores only the combined image, and IndirectOutputs::indirect stays invalid.
  bool write_indirect = true;
  // The screen tiles the scene's geometry may cover (geometry_tile_rect, passes/screen_tiles.h):
  // the pass shades those and gives the others the background's outputs from a variant that reads
  // one image (41% of the paper scene's tiles at 512x512 see only sky). None: every tile.
  std::optional<glm::uvec4> geometry_tiles;
  float env_intensity = 1.0f;
  float env_rotation_deg = 0.0f;
  uint32_t lobe_count = 0;
};

struct IndirectOutputs {
  graph::ImageHandle indirect;  // rgb indirect radiance, a: share of samples whose screen lookup failed
  graph::ImageHandle combined;  // direct + indirect
};

// Throws sgb::InputError for N_D above kMaxDistanceTerms or no samples.
IndirectOutputs add_indirect_gather_pass(graph::Graph& graph, const IndirectInputs& in, const IndirectParams& params);

}  // namespace sgb::passes
