#include "frame/frame.h"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <glm/gtc/packing.hpp>

#include <algorithm>
#include <chrono>
#include <bit>
#include <cmath>
#include <cstring>

#include "frame/distance_rows.h"
#include "passes/copy_passes.h"
#include "core/error.h"
#include "core/log.h"
#include "passes/env_background_pass.h"
#include "passes/gbuffer_pass.h"
#include "passes/sg_direct_pass.h"
#include "shared/hemisphere.h"
#include "shared/sg.h"
#include "shared/sg_direct.h"
#include "shared/sg_visibility.h"
#include "passes/persistent_buffer.h"
#include "passes/screen_tiles.h"
#include "shared/gbuffer.h"
#include "passes/tonemap_pass.h"
#include "passes/antialias_pass.h"
#include "passes/denoise_pass.h"
#include "core/pixel_samples.h"
#include "shared/antialias.h"

namespace sgb {

using namespace graph;

namespace {

// Rows of `terms` floats padded with zeros to `padded` values each.
std::vector<float> pad_rows(std::span<const float> values, uint32_t terms, uint32_t padded) {
  const size_t rows = values.size() / terms;
  std::vector<float> out(rows * padded, 0.0f);
  for (size_t r = 0; r < rows; ++r) std::copy_n(values.begin() + ptrdiff_t(r * terms), terms, out.begin() + ptrdiff_t(r * padded));
  return out;
}

// An even number of floats as half floats, two per uint (the lower one first, as GLSL's
// unpackHalf2x16 reads them).
std::vector<uint32_t> pack_halves(std::span<const float> values) {
  std::vector<uint32_t> packed(values.size() / 2);
  for (size_t i = 0; i < packed.size(); ++i) packed[i] = glm::packHalf2x16(glm::vec2(values[2 * i], values[2 * i + 1]));
  return packed;
}

// The boxes of the BVH's nodes `depth` levels below the root (and of the leaves above that):
// together they hold every triangle, in at most 2^depth boxes.
std::vector<std::pair<glm::vec3, glm::vec3>> top_boxes(const Bvh& bvh, uint32_t depth) {
  std::vector<std::pair<glm::vec3, glm::vec3>> boxes;
  std::vector<std::pair<uint32_t, uint32_t>> todo{{0u, 1u}};  // node, its depth
  while (!todo.empty()) {
    const auto [node, level] = todo.back();
    todo.pop_back();
    for (const gpu::BvhChild& child : {bvh.nodes[node].left, bvh.nodes[node].right}) {
      if (child.ref == SGB_BVH_INVALID) continue;
      const uint32_t count = child.ref >> SGB_BVH_COUNT_SHIFT;
      if (count == 0 && level < depth) {
        todo.emplace_back(child.ref & SGB_BVH_INDEX_MASK, level + 1);
        continue;
      }
      glm::vec3 lo, hi;
      bvh_child_bounds(bvh.header, child, lo, hi);
      boxes.emplace_back(lo, hi);
    }
  }
  return boxes;
}

// A PCA basis (terms x texels, row-major, as the bake stores it) transposed so that a texel's
// values are contiguous: the access pattern of the shaders that reconstruct one texel at a time.
std::vector<float> texel_major(std::span<const float> eigenvectors, uint32_t terms, size_t texels) {
  std::vector<float> basis(texels * terms);
  for (uint32_t j = 0; j < terms; ++j)
    for (size_t t = 0; t < texels; ++t) basis[t * terms + j] = eigenvectors[size_t(j) * texels + t];
  return basis;
}

}  // namespace

FrameRenderer::FrameRenderer(vk::Context& context, const ExecutorOptions& options)
    : context_(context), allocator_(context), pipelines_(context), executor_(context, allocator_, pipelines_, options) {}

FrameRenderer::~FrameRenderer() = default;

void FrameRenderer::set_environment(const EnvironmentMap& map) {
  const ImageF& img = map.radiance;
  if (img.channels != 3 || img.width == 0 || img.height == 0)
    throw Error(fmt::format("environment map {}: expected RGB texels, got {}x{}x{}", map.path, img.width, img.height, img.channels));
  try {
    env_texels_ = passes::PersistentBuffer::upload(executor_, "env-texels", img.texels.data(), img.texels.size() * sizeof(float));
  } catch (const InputError& e) {
    throw InputError(fmt::format("environment map {} ({}x{}): {}", map.path, img.width, img.height, e.what()));
  }
  env_width_ = img.width;
  env_height_ = img.height;
}

const std::vector<std::string>& aov_channel_names() {
  static const std::vector<std::string> names = {"P.X",      "P.Y",      "P.Z",      "N.X",         "N.Y",
                                                 "N.Z",      "Ng.X",     "Ng.Y",     "Ng.Z",        "Z",
                                                 "albedo.R", "albedo.G", "albedo.B", "triangle_id", "material_id",
                                                 "bary.U",   "bary.V"};
  return names;
}

uint32_t aov_channel(std::string_view name) {
  const auto& names = aov_channel_names();
  const auto it = std::find(names.begin(), names.end(), name);
  if (it == names.end()) throw Error(fmt::format("'{}' is not an AOV channel; expected one of {}", name, fmt::join(names, ", ")));
  return uint32_t(it - names.begin());
}

const std::vector<std::string>& direct_aov_channel_names() {
  static const std::vector<std::string> names = {"diffuse.R",   "diffuse.G",   "diffuse.B",   "specLobe.X",
                                                 "specLobe.Y",  "specLobe.Z",  "specLobe.sharpness",
                                                 "specColor.R", "specColor.G", "specColor.B", "specColor.amplitude"};
  return names;
}

const std::vector<std::string>& indirect_aov_channel_names() {
  static const std::vector<std::string> names = {"direct.R", "direct.G", "direct.B", "indirect.R", "indirect.G", "indirect.B",
                                                 "fallback"};
  return names;
}

const char* to_string(Antialiasing aa) {
  switch (aa) {
    case Antialiasing::Off: return "off";
    case Antialiasing::Uniform: return "uniform";
    case Antialiasing::Adaptive: return "adaptive";
  }
  return "?";
}

Antialiasing parse_antialiasing(const std::string& name) {
  for (Antialiasing a : {Antialiasing::Off, Antialiasing::Uniform, Antialiasing::Adaptive})
    if (name == to_string(a)) return a;
  throw InputError(fmt::format("antialiasing '{}' is not known; expected off, uniform or adaptive", name));
}

namespace {
uint32_t aa_samples_per_frame(const FrameSettings& s) { return s.aa == Antialiasing::Off ? 1u : s.pixel_samples; }
// The base sample's place in frame f's block of S points: frame 0's is the point nearest the
// pixel's centre (the base sample alone carries the pixel's indirect light when the sub-samples
// reuse it, and a point sample off the centre errs by the gradient: the indirect layer's relMSE
// against its box-filtered truth was 0.037 from the S = 4 block's first point, 0.35 pixels off
// each axis, against 0.027 from the centre), then the next point each frame, so that over frames
// the base visits every stratum.
uint32_t aa_base_rotation(uint32_t frame, uint32_t samples) {
  uint32_t nearest = 0;
  float best = 1e30f;
  for (uint32_t j = 0; j < samples; ++j) {
    const glm::vec2 d = centred_pixel_sample(j, samples) - 0.5f;
    if (glm::dot(d, d) < best) {
      best = glm::dot(d, d);
      nearest = j;
    }
  }
  return (nearest + frame) % samples;
}
}  // namespace

glm::vec2 base_pixel_offset(const FrameSettings& s) {
  if (s.base_offset) return *s.base_offset;
  if (s.aa == Antialiasing::Off && !s.jitter) return glm::vec2(0.0f);
  const uint32_t S = aa_samples_per_frame(s);
  return centred_pixel_sample(s.aa_frame * S + aa_base_rotation(s.aa_frame, S), S) - 0.5f;
}

bool is_glossy(const Material& m) { return m.metallic > 0.0f || m.roughness < kGlossyRoughness; }

void FrameRenderer::set_light_lobes(std::span<const gpu::SgLightLobe> lobes) {
  if (lobes.empty()) throw InputError("set_light_lobes: no lobes; fit the environment with at least one lobe");
  for (size_t k = 0; k < lobes.size(); ++k) {
    const gpu::SgLightLobe& l = lobes[k];
    const float values[] = {l.axis_sharpness.x, l.axis_sharpness.y, l.axis_sharpness.z, l.axis_sharpness.w,
                            l.amplitude.x,      l.amplitude.y,      l.amplitude.z};
    for (float v : values)
      if (!std::isfinite(v))
        throw InputError(fmt::format("environment lobe {} of {} has a non-finite value; refit the environment", k, lobes.size()));
    if (!(l.axis_sharpness.w > 0.0f) || l.amplitude.x < 0.0f || l.amplitude.y < 0.0f || l.amplitude.z < 0.0f)
      throw InputError(fmt::format("environment lobe {} of {}: expected sharpness > 0 and non-negative amplitudes, got "
                                   "sharpness {} and amplitude ({}, {}, {})",
                                   k, lobes.size(), l.axis_sharpness.w, l.amplitude.x, l.amplitude.y, l.amplitude.z));
  }
  // Sharpest first (stable): the traced lobes (a sun) and the sharp ones are then prefixes, which
  // the passes loop over separately from the broad ones. Axes unit and sharpness clamped here, and
  // the accurate cosine's per-lobe constants, once instead of once per pixel.
  std::vector<gpu::SgLightLobe> prepared(lobes.begin(), lobes.end());
  std::stable_sort(prepared.begin(), prepared.end(), [](const gpu::SgLightLobe& a, const gpu::SgLightLobe& b) {
    return a.axis_sharpness.w > b.axis_sharpness.w;
  });
  lobe_sharpness_.clear();
  for (gpu::SgLightLobe& l : prepared) {
    const float sharpness = gpu::sg_clamp_sharpness(l.axis_sharpness.w);
    const glm::vec3 axis = gpu::sg_safe_normalize(glm::vec3(l.axis_sharpness), glm::vec3(0.0f, 0.0f, 1.0f));
    l.axis_sharpness = glm::vec4(axis, sharpness);
    l.amplitude.w = 20.0f + std::log(std::max(sharpness, 1.0f));
    const gpu::SgCosineConstants k = gpu::sg_clamped_cosine_constants(sharpness);
    l.cosine0 = k.c0;
    l.cosine1 = k.c1;
    lobe_sharpness_.push_back(sharpness);
  }
  // Padded to SGB_MAX_LIGHT_LOBES: the passes read the lobes as a uniform buffer of that size.
  if (prepared.size() > SGB_MAX_LIGHT_LOBES)
    throw InputError(fmt::format("set_light_lobes: {} lobes; the passes take at most {}: fit fewer (--lobes)",
                                 prepared.size(), SGB_MAX_LIGHT_LOBES));
  // sg-direct's per-lobe tables (shared/sg_direct.h): each lobe's accurate clamped cosine over
  // cos in [-1, 1], then its visible part over z = sqrt(sharpness) * ssdf in [-Z, Z]; lobe k's
  // starts at k * SGB_COSINE_LUT_INTERVALS in each half. Entries are (f(x_i), f(x_i+1) - f(x_i)).
  constexpr uint32_t n = SGB_COSINE_LUT_INTERVALS;
  std::vector<glm::vec2> lut(2 * prepared.size() * n);
  const auto tabulate = [&](size_t first, const auto& x_at, const auto& f) {
    float next = f(x_at(0));
    for (uint32_t i = 0; i < n; ++i) {
      const float here = next;
      next = f(x_at(i + 1));
      lut[first + i] = glm::vec2(here, next - here);
    }
  };
  for (size_t k = 0; k < prepared.size(); ++k) {
    const gpu::SgCosineConstants c{prepared[k].cosine0, prepared[k].cosine1};
    tabulate(k * n, [](uint32_t i) { return -1.0f + 2.0f * float(i) / float(n); },
             [&](float x) { return gpu::sg_clamped_cosine_accurate_at(c, x); });
    // visible_part at ssdf = z / sqrt(sharpness) (|z| <= Z < sqrt(sharpness) pi / 2), cut as it cuts.
    const float sharpness = prepared[k].axis_sharpness.w;
    tabulate((prepared.size() + k) * n, [](uint32_t i) { return (2.0f * float(i) / float(n) - 1.0f) * SGB_VISIBLE_LUT_Z; },
             [&](float z) {
      if (z >= SGB_VISIBLE_LUT_Z) return 1.0f;
      if (z <= -SGB_VISIBLE_LUT_Z) return 0.0f;
      return gpu::visible_part(sharpness, z / std::sqrt(sharpness));
    });
  }
  cosine_lut_ = passes::PersistentBuffer::upload(executor_, "cosine-lut", lut.data(), lut.size() * sizeof(glm::vec2),
                                                 VK_FORMAT_R32G32_SFLOAT);
  prepared.resize(SGB_MAX_LIGHT_LOBES, gpu::SgLightLobe{});
  lobes_ = passes::PersistentBuffer::upload(executor_, "env-lobes", prepared.data(), prepared.size() * sizeof(gpu::SgLightLobe));
  lobe_count_ = uint32_t(lobes.size());
  vis_table_key_.reset();
}

void FrameRenderer::set_visibility(uint32_t resolution, uint32_t terms, std::span<const float> mean,
                                   std::span<const float> eigenvectors, std::span<const float> coefficients) {
  if (!scene_) throw Error("FrameRenderer::set_visibility: no scene; call set_scene first");
  const size_t texels = size_t(resolution) * resolution;
  if (resolution == 0 || terms == 0 || mean.size() != texels || eigenvectors.size() != texels * terms ||
      coefficients.size() != size_t(vertex_count_) * terms)
    throw InputError(fmt::format("the bake's visibility does not match the scene: R_v {}, N_V {}, {} mean texels, {} "
                                 "eigenvector values, {} coefficients for {} vertices; expected {}, {} and {}: rebake the scene",
                                 resolution, terms, mean.size(), eigenvectors.size(), coefficients.size(), vertex_count_,
                                 texels, texels * terms, size_t(vertex_count_) * terms));
  if (terms > passes::kMaxVisibilityTerms)
    throw InputError(fmt::format("the bake's visibility has {} PCA terms; the direct pass reads at most {}: rebake with "
                                 "--visibility-terms {} or fewer",
                                 terms, passes::kMaxVisibilityTerms, passes::kMaxVisibilityTerms));
  // Texel buffers, a texel's values (a vertex's coefficients) together and padded to a multiple of
  // 4: vertex-visibility reads them as vec4s.
  const uint32_t padded = (terms + 3) / 4 * 4;
  const std::vector<float> basis = pad_rows(texel_major(eigenvectors, terms, texels), terms, padded);
  const std::vector<float> coeffs = pad_rows(coefficients, terms, padded);
  vis_mean_ = passes::PersistentBuffer::upload(executor_, "vis-mean", mean.data(), mean.size_bytes(), VK_FORMAT_R32_SFLOAT);
  vis_basis_ = passes::PersistentBuffer::upload(executor_, "vis-basis", basis.data(), basis.size() * sizeof(float),
                                                VK_FORMAT_R32G32B32A32_SFLOAT);
  vis_coefficients_ = passes::PersistentBuffer::upload(executor_, "vis-coefficients", coeffs.data(),
                                                       coeffs.size() * sizeof(float), VK_FORMAT_R32G32B32A32_SFLOAT);
  vis_resolution_ = resolution;
  vis_terms_ = terms;
  vis_table_key_.reset();
}

void FrameRenderer::set_distance_maps(uint32_t resolution, uint32_t terms, float distance_scale, std::span<const float> mean,
                                      std::span<const float> eigenvectors, std::span<const float> coefficients) {
  if (!scene_) throw Error("FrameRenderer::set_distance_maps: no scene; call set_scene first");
  const size_t texels = size_t(resolution) * resolution;
  if (resolution == 0 || terms == 0 || mean.size() != texels || eigenvectors.size() != texels * terms ||
      coefficients.size() != size_t(vertex_count_) * terms || !(distance_scale > 0.0f))
    throw InputError(fmt::format("the bake's distance maps do not match the scene: R {}, N_D {}, scale {}, {} mean texels, "
                                 "{} eigenvector values, {} coefficients for {} vertices: rebake the scene",
                                 resolution, terms, distance_scale, mean.size(), eigenvectors.size(), coefficients.size(),
                                 vertex_count_));
  if (terms > passes::kMaxDistanceTerms)
    throw InputError(fmt::format("the bake has {} distance PCA terms; the indirect pass reads at most {}: rebake with "
                                 "--terms {} or fewer",
                                 terms, passes::kMaxDistanceTerms, passes::kMaxDistanceTerms));
  // A vertex's coefficients as half floats, padded to a multiple of 8: the gather reads them as
  // uvec4s of 8 halves. A texel's basis values and mean as one row (frame/distance_rows.h).
  const uint32_t padded = (terms + 7) / 8 * 8;
  const std::vector<float> transposed = texel_major(eigenvectors, terms, texels);
  const std::vector<uint32_t> rows = pack_distance_rows(pad_rows(transposed, terms, padded), mean, padded);
  const std::vector<uint32_t> coeffs = pack_halves(pad_rows(coefficients, terms, padded));
  map_rows_ = passes::PersistentBuffer::upload(executor_, "map-rows", rows.data(), rows.size() * sizeof(uint32_t),
                                               VK_FORMAT_R32G32B32A32_UINT);
  map_coefficients_ = passes::PersistentBuffer::upload(executor_, "map-coefficients", coeffs.data(),
                                                       coeffs.size() * sizeof(uint32_t), VK_FORMAT_R32G32B32A32_UINT);
  map_resolution_ = resolution;
  map_terms_ = terms;
  map_scale_ = distance_scale;
  map_miss_below_ = gpu::sgb_miss_threshold(distance_scale, scene_diagonal_);
}

void FrameRenderer::set_scene(const Scene& scene, const BvhBuildOptions& bvh_options) {
  scene_.reset();
  geometry_boxes_.clear();
  vis_mean_.reset();
  vis_basis_.reset();
  vis_coefficients_.reset();
  vis_table_.reset();
  vis_irradiance_.reset();
  vis_table_key_.reset();
  if (scene.triangles.empty()) return;
  const Bvh bvh = build_bvh(scene.positions, scene.triangles, bvh_options);
  bvh_stats_ = bvh.stats;
  geometry_boxes_ = top_boxes(bvh, 6);
  log_info(fmt::format("BVH of {}: {} triangles, {} nodes, {} leaves, depth {}, SAH cost {:.2f}, built in {:.1f} ms",
                       scene.source, scene.triangles.size(), bvh.stats.node_count, bvh.stats.leaf_count, bvh.stats.max_depth,
                       bvh.stats.sah_cost, bvh.stats.build_ms));
  scene_ = std::make_unique<DeviceScene>(executor_, scene, bvh);
  base_colors_.clear();
  any_glossy_ = false;
  for (const Material& m : scene.materials) {
    base_colors_.push_back(m.base_color);
    any_glossy_ = any_glossy_ || is_glossy(m);
  }
  vertex_count_ = uint32_t(scene.positions.size());
  scene_diagonal_ = glm::length(scene.bounds_max - scene.bounds_min);
  map_rows_.reset();
  map_coefficients_.reset();
}

FrameResult FrameRenderer::render(const FrameSettings& s) {
  if (!env_texels_) throw Error("FrameRenderer::render: no environment map; call set_environment first");
  if (s.read_aovs && !scene_) throw Error("FrameRenderer::render: AOVs requested without a scene; call set_scene first");
  if (s.pixel_samples == 0 || s.pixel_samples > SGB_AA_MAX_SAMPLES)
    throw InputError(fmt::format("{} sub-samples per pixel: expected 1 to {} (--pixel-samples)", s.pixel_samples,
                                 SGB_AA_MAX_SAMPLES));
  const glm::vec2 offset = base_pixel_offset(s);
  // Sub-samples need a scene to trace (the environment alone is smooth at the pixel scale).
  const bool antialias = scene_ && s.aa != Antialiasing::Off && s.pixel_samples > 1;
  Graph g;
  BufferHandle texels = env_texels_->import(g);

  ImageHandle radiance;
  passes::GBufferOutputs primary;
  passes::SceneBuffers scene;
  if (scene_) {
    scene = scene_->import(g);
    primary = passes::add_gbuffer_pass(g, {scene, texels, env_width_, env_height_},
                                       {s.camera, s.width, s.height, s.env_rotation_deg, s.env_intensity, offset, s.background},
                                       context_.largest_device_local_heap_bytes());
    radiance = primary.radiance;
  } else {
    radiance = passes::add_env_background_pass(g, {texels, env_width_, env_height_},
                                               {s.camera, s.width, s.height, s.env_rotation_deg, s.env_intensity})
                   .radiance;
  }
  passes::SgDirectOutputs direct;
  ImageHandle indirect_image;
  // What the antialiasing stack repeats: the direct pass's and the gather's inputs and settings.
  std::optional<passes::SgDirectInputs> direct_in;
  std::optional<passes::SgDirectParams> direct_params;
  std::optional<passes::IndirectInputs> indirect_in;
  std::optional<passes::IndirectParams> indirect_params;
  std::optional<VisTableKey> pending_key;  // what the table will hold if this graph runs vertex-visibility
  FrameResult result;
  const bool indirect = s.shading == Shading::Indirect || s.shading == Shading::Combined;
  if (indirect && !map_rows_)
    throw Error("FrameRenderer::render: indirect shading without distance maps; call set_distance_maps first");
  if (indirect && (!vis_mean_ || !s.shadows))
    throw Error("FrameRenderer::render: indirect shading needs the bake's visibility (set_visibility, shadows on)");
  if (s.shading != Shading::None) {
    if (!scene_) throw Error("FrameRenderer::render: direct shading without a scene; call set_scene first");
    if (!lobes_) throw Error("FrameRenderer::render: direct shading without light lobes; call set_light_lobes first");
    const BufferHandle lobes = lobes_->import(g);
    const bool shadows = s.shadows && vis_mean_ != nullptr;
    const bool specular = s.specular.value_or(any_glossy_);
    BufferHandle table, irradiance;
    VkBufferView table_texels = VK_NULL_HANDLE;
    if (shadows) {
      const uint64_t table_bytes = uint64_t(vertex_count_) * lobe_count_ * 8;
      if (!vis_table_ || vis_table_->size_bytes() < table_bytes) {
        const std::vector<uint8_t> zeros(table_bytes);
        vis_table_ = passes::PersistentBuffer::upload(executor_, "vertex-visibility-table", zeros.data(), zeros.size(),
                                                      VK_FORMAT_R32G32_SFLOAT);
        vis_table_key_.reset();
      }
      if (!vis_irradiance_) {
        const std::vector<uint8_t> zeros(size_t(vertex_count_) * 16);
        vis_irradiance_ = passes::PersistentBuffer::upload(executor_, "vertex-irradiance", zeros.data(), zeros.size());
        vis_table_key_.reset();
      }
      table = vis_table_->import(g);
      table_texels = vis_table_->texel_view();
      irradiance = vis_irradiance_->import(g);
      const VisTableKey wanted{s.env_rotation_deg, specular, s.cosine};
      const bool current = vis_table_key_ && vis_table_key_->rotation_deg == wanted.rotation_deg &&
                           vis_table_key_->cosine == wanted.cosine && (vis_table_key_->lobe_axis || !specular);
      if (!current) {
        const passes::VisibilityBuffers vis{vis_mean_->import(g), vis_basis_->import(g), vis_coefficients_->import(g),
                                            vis_resolution_, vis_terms_, vis_mean_->texel_view(), vis_basis_->texel_view(),
                                            vis_coefficients_->texel_view(), scene.vertex_texels};
        const passes::VertexVisibilityOutputs o = passes::add_vertex_visibility_pass(
            g, scene.vertices, lobes, vis, table, irradiance, {vertex_count_, lobe_count_, s.env_rotation_deg, specular, s.cosine});
        table = o.table;
        irradiance = o.irradiance;
        vis_table_key_.reset();  // until a graph that ran the pass has executed (below)
        pending_key = wanted;
      }
    } else {
      if (!dummy_) {
        const float zeros[4] = {};
        dummy_ = passes::PersistentBuffer::upload(executor_, "dummy", zeros, sizeof(zeros), VK_FORMAT_R32G32_SFLOAT);
      }
      table = dummy_->import(g);
      table_texels = dummy_->texel_view();
    }
    // The screen tiles the geometry may cover, once for the frame's three per-pixel passes.
    std::optional<glm::uvec4> geometry_tiles;
    if (s.screen_tiles) geometry_tiles = passes::geometry_tile_rect(s.camera, s.width, s.height, geometry_boxes_);
    passes::SgDirectParams dp;
    dp.camera = s.camera;
    dp.width = s.width;
    dp.height = s.height;
    dp.lobe_count = lobe_count_;
    dp.env_rotation_deg = s.env_rotation_deg;
    dp.env_intensity = s.env_intensity;
    dp.cosine = s.cosine;
    dp.specular = specular;
    dp.lookup = indirect;  // the gather reads sg-direct's packed lookup image
    dp.geometry_tiles = geometry_tiles;
    // The layer images: for the AOVs, and for the glossy gather's re-evaluation (spec lobe, colour).
    dp.layers = s.read_direct_aovs || (indirect && any_glossy_);
    dp.shadows = shadows;
    for (uint32_t k = 0; k < lobe_count_; ++k) {
      if (k < 32 && s.traced_shadow_sharpness > 0.0f && lobe_sharpness_[k] >= s.traced_shadow_sharpness) dp.traced_count = k + 1;
      if (lobe_sharpness_[k] >= SGB_BROAD_LOBE_SHARPNESS) dp.sharp_end = k + 1;
    }
    dp.sharp_end = std::max(dp.sharp_end, dp.traced_count);
    direct_in = passes::SgDirectInputs{scene, lobes, table, table_texels, primary.position, primary.normal, primary.geometric,
                                       primary.barycentrics, primary.radiance, cosine_lut_->import(g), cosine_lut_->texel_view()};
    direct_params = dp;
    direct = passes::add_sg_direct_pass(g, *direct_in, dp);
    radiance = direct.total;
    result.specular = dp.specular;
    result.shadowed = shadows;
    if (indirect) {
      passes::IndirectParams ip;
      ip.camera = s.camera;
      ip.width = s.width;
      ip.height = s.height;
      ip.samples = s.samples;
      ip.seed = s.seed;
      ip.fallback = s.fallback;
      ip.trace_all = s.trace_all;
      ip.exact = s.exact_interpolation;
      ip.specular_sampling = s.specular_sampling;
      ip.glossy_materials = any_glossy_;
      ip.uniform = s.uniform_hemisphere;
      ip.deferred_fallback = s.deferred_fallback;
      ip.write_indirect = s.shading == Shading::Indirect || s.read_indirect_aovs;
      ip.geometry_tiles = geometry_tiles;
      ip.env_rotation_deg = s.env_rotation_deg;
      ip.lobe_count = lobe_count_;
      ip.env_intensity = s.env_intensity;
      ip.pixel_offset = offset;
      // Antialiasing that reuses the base sample's indirect light needs it on its own, as does the denoiser.
      if (antialias && s.aa_indirect_samples == 0) ip.write_indirect = true;
      if (s.denoise_iterations > 0) ip.write_indirect = true;
      const passes::DistanceMapBuffers maps{map_rows_->import(g), map_coefficients_->import(g), map_rows_->texel_view(),
                                            map_coefficients_->texel_view(), map_resolution_, map_terms_, map_scale_, map_miss_below_};
      indirect_in = passes::IndirectInputs{scene, maps, primary.position, primary.normal, primary.geometric, primary.barycentrics,
                                           direct.lookup, direct.total, irradiance, lobes, table, table_texels, direct.spec_lobe,
                                           direct.spec_color, {}, {}};
      indirect_params = ip;
      passes::IndirectOutputs io = passes::add_indirect_gather_pass(g, *indirect_in, ip);
      if (s.denoise_iterations > 0) {
        passes::DenoiseParams np;
        np.width = s.width;
        np.height = s.height;
        np.iterations = s.denoise_iterations;
        np.luminance = s.denoise_luminance;
        const passes::DenoiseOutputs dn = passes::add_indirect_denoise_pass(
            g, passes::DenoiseInputs{scene, io.indirect, primary.position, primary.normal, primary.geometric, direct.total}, np);
        io.indirect = dn.indirect;
        io.combined = dn.combined;
      }
      radiance = s.shading == Shading::Combined ? io.combined : io.indirect;
      indirect_image = io.indirect;
    }
  }
  // Antialiasing: the tiles' sub-sample counts from the base frame, then the sub-samples 1 .. S-1
  // stacked in layers (as many per batch as fit the device), each batch's passes as the base
  // frame's over the stack, added to the base frame's radiance; the last batch divides.
  ImageHandle aa_count;
  if (antialias) {
    const uint32_t S = s.pixel_samples;
    passes::AaClassifyParams cp;
    cp.width = s.width;
    cp.height = s.height;
    cp.samples = S;
    cp.uniform = s.aa == Antialiasing::Uniform;
    cp.normal_cos = s.aa_normal_cos;
    cp.plane_distance = s.aa_plane_distance;
    cp.contrast = s.aa_contrast;
    const passes::AaPlan plan = passes::add_aa_classify_pass(
        g, {primary.position, primary.normal, primary.geometric, s.shading == Shading::None ? primary.radiance : direct.total}, cp);
    const uint32_t pitch = passes::aa_layer_pitch(s.height);
    // The stack's G-buffer takes at most half of what the G-buffer may (the passes after it
    // store about as much again).
    const uint64_t most = passes::gbuffer_max_pixels(context_.largest_device_local_heap_bytes()) / 2;
    const uint32_t per_batch = uint32_t(std::clamp<uint64_t>(most / (uint64_t(s.width) * pitch), 1, S - 1));
    // The sub-samples' indirect light: gathered with aa_indirect_samples each, or (0) the base
    // sample's reused: the sub-samples shade direct light only and the pixel's indirect light is
    // its base sample's (its aliasing costs little: relMSE 0.00543 against 0.00524 gathered with
    // N_s / S each on the paper scene, 256x192, S 4, for ~70 ms less; NOTES.md).
    const bool gather_layers = indirect && s.aa_indirect_samples > 0;
    const bool reuse_indirect = indirect && !gather_layers;
    ImageHandle sum = reuse_indirect ? direct.total : radiance;
    // The indirect AOVs (direct and indirect light) are antialiased as the radiance is, so that
    // they still add up to it.
    const bool aa_layers = s.read_indirect_aovs && indirect_image.valid();
    ImageHandle direct_sum = direct.total, indirect_sum = indirect_image;
    for (uint32_t first = 0, batch = 0; first < S - 1; first += per_batch, ++batch) {
      const uint32_t layers = std::min(per_batch, S - 1 - first);
      const std::string sfx = batch == 0 ? "-aa" : fmt::format("-aa{}", batch + 1);
      passes::GBufferAaParams ap;
      ap.first_sample = first + 1;
      ap.layers = layers;
      ap.pattern_first = s.aa_frame * S;  // sub-sample i: point f S + (rotation + i) mod S
      ap.pattern_rotation = aa_base_rotation(s.aa_frame, S);
      ap.samples = S;
      passes::GBufferOutputs stack = passes::add_gbuffer_aa_pass(
          g, {scene, texels, env_width_, env_height_},
          {s.camera, s.width, s.height, s.env_rotation_deg, s.env_intensity, glm::vec2(0.0f), s.background}, plan.list, ap,
          context_.largest_device_local_heap_bytes());
      ImageHandle layer_radiance = stack.radiance, layer_direct, layer_indirect;
      if (s.shading != Shading::None) {
        passes::SgDirectInputs di = *direct_in;
        di.position = stack.position;
        di.normal = stack.normal;
        di.geometric = stack.geometric;
        di.barycentrics = stack.barycentrics;
        di.background = stack.radiance;
        passes::SgDirectParams dp = *direct_params;
        dp.height = layers * pitch;
        dp.geometry_tiles.reset();  // the stack's tiles are skipped by gbuffer-aa's marks instead
        dp.lookup = false;          // the stack's gather looks x_k up on the base frame
        dp.layers = false;
        dp.name_suffix = sfx;
        const passes::SgDirectOutputs sd = passes::add_sg_direct_pass(g, di, dp);
        layer_radiance = layer_direct = sd.total;
        if (gather_layers) {
          passes::IndirectInputs ii = *indirect_in;
          ii.position = stack.position;
          ii.normal = stack.normal;
          ii.geometric = stack.geometric;
          ii.barycentrics = stack.barycentrics;
          ii.direct = sd.total;
          ii.screen_geometric = primary.geometric;
          ii.screen_barycentrics = primary.barycentrics;
          passes::IndirectParams ip = *indirect_params;
          ip.height = layers * pitch;
          ip.screen_height = s.height;
          ip.samples = s.aa_indirect_samples;
          ip.write_indirect = s.shading == Shading::Indirect || aa_layers;
          ip.geometry_tiles.reset();
          ip.name_suffix = sfx;
          const passes::IndirectOutputs io = passes::add_indirect_gather_pass(g, ii, ip);
          layer_radiance = s.shading == Shading::Combined ? io.combined : io.indirect;
          layer_indirect = io.indirect;
        }
      }
      const bool last = first + layers >= S - 1;
      // Reusing the base's indirect light: the mean direct light plus it (indirect mode: it alone).
      ImageHandle addend;
      if (reuse_indirect && last) addend = indirect_image;
      const passes::AaAccumulateOutputs acc = passes::add_aa_accumulate_pass(
          g, sum, layer_radiance, plan, s.width, s.height, first, layers, last,
          batch == 0 ? std::string("aa-accumulate") : fmt::format("aa-accumulate{}", batch + 1), addend,
          s.shading == Shading::Indirect ? 0.0f : 1.0f);
      sum = acc.radiance;
      if (last) aa_count = acc.count;
      if (aa_layers) {
        const std::string n = batch == 0 ? std::string() : fmt::format("{}", batch + 1);
        direct_sum = passes::add_aa_accumulate_pass(g, direct_sum, layer_direct, plan, s.width, s.height, first, layers, last,
                                                    "aa-accumulate-direct" + n)
                         .radiance;
        if (gather_layers)
          indirect_sum = passes::add_aa_accumulate_pass(g, indirect_sum, layer_indirect, plan, s.width, s.height, first,
                                                        layers, last, "aa-accumulate-indirect" + n)
                             .radiance;
      }
    }
    radiance = sum;
    if (aa_layers) {
      direct.total = direct_sum;
      indirect_image = indirect_sum;
    }
  }
  // The preview is always declared; when nobody reads it back the graph culls it.
  passes::TonemapOutputs preview = passes::add_tonemap_pass(g, radiance, s.exposure_ev);

  BufferHandle radiance_readback, preview_readback;
  BufferHandle gbuffer_readback[4];
  if (s.read_radiance) radiance_readback = passes::add_image_readback_pass(g, "readback-radiance", radiance);
  if (s.read_preview) preview_readback = passes::add_image_readback_pass(g, "readback-preview", preview.preview);
  if (s.read_aovs) {
    gbuffer_readback[0] = passes::add_image_readback_pass(g, "readback-gbuffer-position", primary.position);
    gbuffer_readback[1] = passes::add_image_readback_pass(g, "readback-gbuffer-normal", primary.normal);
    gbuffer_readback[2] = passes::add_image_readback_pass(g, "readback-gbuffer-geometric", primary.geometric);
    gbuffer_readback[3] = passes::add_image_readback_pass(g, "readback-gbuffer-barycentrics", primary.barycentrics);
  }
  BufferHandle indirect_readback[2];
  const bool read_indirect = s.read_indirect_aovs && indirect_image.valid();
  if (read_indirect) {
    indirect_readback[0] = passes::add_image_readback_pass(g, "readback-direct-radiance", direct.total);
    indirect_readback[1] = passes::add_image_readback_pass(g, "readback-indirect", indirect_image);
  }
  BufferHandle direct_readback[3];
  const bool read_direct = s.read_direct_aovs && s.shading != Shading::None;
  if (read_direct) {
    direct_readback[0] = passes::add_image_readback_pass(g, "readback-direct-diffuse", direct.diffuse);
    direct_readback[1] = passes::add_image_readback_pass(g, "readback-direct-spec-lobe", direct.spec_lobe);
    direct_readback[2] = passes::add_image_readback_pass(g, "readback-direct-spec-color", direct.spec_color);
  }
  BufferHandle aa_count_readback;
  if (s.read_aa_samples && aa_count.valid()) aa_count_readback = passes::add_image_readback_pass(g, "readback-aa-samples", aa_count);
  result.report = executor_.execute(g);
  for (const graph::PassTiming& t : result.report.passes)
    if (t.name == "vertex-visibility") vis_table_key_ = pending_key;
  if (s.dump_graph) {
    result.graph_dump = g.dump_text();
    result.graph_dot = g.dump_graphviz();
  }
  if (s.read_radiance) {
    ImageF img(s.width, s.height, 4);
    std::memcpy(img.texels.data(), executor_.mapped(g, radiance_readback), img.texels.size() * sizeof(float));
    result.radiance = std::move(img);
  }
  if (s.read_aa_samples) {
    ImageF count(s.width, s.height, 1);
    if (aa_count_readback.valid())
      std::memcpy(count.texels.data(), executor_.mapped(g, aa_count_readback), count.texels.size() * sizeof(float));
    else
      std::fill(count.texels.begin(), count.texels.end(), 1.0f);
    result.aa_samples = std::move(count);
  }
  if (s.read_preview) {
    std::vector<uint8_t> bytes(size_t(s.width) * s.height * 4);
    std::memcpy(bytes.data(), executor_.mapped(g, preview_readback), bytes.size());
    result.preview_rgba8 = std::move(bytes);
  }
  if (s.read_aovs) {
    const glm::vec4* attribute[4];
    for (int a = 0; a < 4; ++a) attribute[a] = static_cast<const glm::vec4*>(executor_.mapped(g, gbuffer_readback[a]));
    ImageF aovs(s.width, s.height, uint32_t(aov_channel_names().size()));
    for (uint32_t y = 0; y < s.height; ++y)
      for (uint32_t x = 0; x < s.width; ++x) {
        const size_t i = size_t(y) * s.width + x;
        const glm::vec4 p = attribute[0][i], n = attribute[1][i], ng = attribute[2][i], bary = attribute[3][i];
        const uint32_t triangle = std::bit_cast<uint32_t>(ng.w);
        const uint32_t material = std::bit_cast<uint32_t>(n.w);
        const bool hit = triangle != SGB_BVH_INVALID;
        const glm::vec3 albedo = hit && material < base_colors_.size() ? base_colors_[material] : glm::vec3(0.0f);
        const float values[] = {p.x,      p.y,      p.z,      n.x,      n.y,
                                n.z,      ng.x,     ng.y,     ng.z,     p.w,
                                albedo.r, albedo.g, albedo.b, hit ? float(triangle) : -1.0f, hit ? float(material) : -1.0f,
                                bary.x,   bary.y};
        for (uint32_t c = 0; c < aovs.channels; ++c) aovs.at(x, y, c) = values[c];
      }
    result.aovs = std::move(aovs);
  }
  if (read_direct) {
    const glm::vec4* attribute[3];
    for (int a = 0; a < 3; ++a) attribute[a] = static_cast<const glm::vec4*>(executor_.mapped(g, direct_readback[a]));
    ImageF aovs(s.width, s.height, uint32_t(direct_aov_channel_names().size()));
    for (size_t i = 0; i < size_t(s.width) * s.height; ++i) {
      const glm::vec4 d = attribute[0][i], l = attribute[1][i], c = attribute[2][i];
      const float values[] = {d.x, d.y, d.z, l.x, l.y, l.z, l.w, c.x, c.y, c.z, c.w};
      for (uint32_t ch = 0; ch < aovs.channels; ++ch) aovs.texels[i * aovs.channels + ch] = values[ch];
    }
    result.direct_aovs = std::move(aovs);
  }
  if (read_indirect) {
    const auto* d = static_cast<const glm::vec4*>(executor_.mapped(g, indirect_readback[0]));
    const auto* ind = static_cast<const glm::vec4*>(executor_.mapped(g, indirect_readback[1]));
    ImageF aovs(s.width, s.height, uint32_t(indirect_aov_channel_names().size()));
    for (size_t i = 0; i < size_t(s.width) * s.height; ++i) {
      const float values[] = {d[i].x, d[i].y, d[i].z, ind[i].x, ind[i].y, ind[i].z, ind[i].w};
      for (uint32_t ch = 0; ch < aovs.channels; ++ch) aovs.texels[i * aovs.channels + ch] = values[ch];
    }
    result.indirect_aovs = std::move(aovs);
  }
  return result;
}

AccumulatedFrame render_accumulated(FrameRenderer& renderer, const FrameSettings& settings, uint32_t frames,
                                    double time_budget_s, const AccumulationState* resume,
                                    const std::function<bool()>& stop) {
  if (frames == 0 && !(time_budget_s > 0.0))
    throw InputError("accumulation: neither a frame count nor a time budget; give --accumulate N or --time-budget S");
  AccumulatedFrame out;
  AccumulationState& st = out.state;
  const size_t texels = size_t(settings.width) * settings.height * 4;
  if (resume && resume->frames > 0) {
    if (resume->width != settings.width || resume->height != settings.height || resume->channels != 4 ||
        resume->sum.size() != texels || resume->sum_sq.size() != texels)
      throw InputError(fmt::format("accumulation: the state to resume is {}x{}x{} but the frame is {}x{}x4; resume "
                                   "with the settings that made it, or start again",
                                   resume->width, resume->height, resume->channels, settings.width, settings.height));
    if (frames > 0 && resume->frames >= frames)
      throw InputError(fmt::format("accumulation: the state to resume already holds {} frame(s) and {} were asked for; "
                                   "ask for more frames (--accumulate N with N > {})",
                                   resume->frames, frames, resume->frames));
    st = *resume;
  } else {
    st = AccumulationState{settings.width, settings.height, 4, 0, 0.0, std::vector<double>(texels, 0.0),
                           std::vector<double>(texels, 0.0), {}};
  }
  const auto start = std::chrono::steady_clock::now();
  double fastest_ms = 1e300, run_gpu_ms = 0.0;
  for (uint32_t f = st.frames; frames == 0 || f < frames; ++f) {
    // Stop before a frame that would overrun the budget at the fastest frame so far (the first
    // one also runs the once-per-lighting passes).
    if (out.rendered > 0 && time_budget_s > 0.0 && (run_gpu_ms + fastest_ms) * 1e-3 > time_budget_s) break;
    if (out.rendered > 0 && stop && stop()) break;
    FrameSettings s = settings;
    s.aa_frame = settings.aa_frame + f;
    s.seed = settings.seed + f;
    s.jitter = true;
    if (settings.denoise_frames > 0 && f >= settings.denoise_frames) s.denoise_iterations = 0;
    s.read_radiance = true;
    if (out.rendered > 0) {
      s.read_aovs = s.read_direct_aovs = s.read_indirect_aovs = s.read_preview = s.dump_graph = false;
    }
    FrameResult r = renderer.render(s);
    const ImageF& img = *r.radiance;
    if (img.texels.size() != texels) throw Error("internal: an accumulated frame is not width x height x 4");
    for (size_t i = 0; i < texels; ++i) {
      const double v = img.texels[i];
      st.sum[i] += v;
      st.sum_sq[i] += v * v;
    }
    if (r.aa_samples) {
      if (st.aa_samples.empty()) st.aa_samples.assign(size_t(img.width) * img.height, 0.0);
      for (size_t i = 0; i < r.aa_samples->texels.size(); ++i) st.aa_samples[i] += r.aa_samples->texels[i];
    }
    double frame_ms = 0.0;
    for (const graph::PassTiming& t : r.report.passes) frame_ms += t.gpu_ms;
    run_gpu_ms += frame_ms;
    st.gpu_ms += frame_ms;
    fastest_ms = std::min(fastest_ms, frame_ms);
    if (out.rendered == 0) out.first = std::move(r);
    ++out.rendered;
    ++st.frames;
  }
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  out.frames = st.frames;
  out.gpu_ms = st.gpu_ms;
  const double n = double(st.frames);
  out.radiance = ImageF(settings.width, settings.height, 4);
  out.variance = ImageF(settings.width, settings.height, 3);
  for (size_t p = 0; p < size_t(settings.width) * settings.height; ++p)
    for (uint32_t c = 0; c < 4; ++c) {
      const size_t i = p * 4 + c;
      const double mean = st.sum[i] / n;
      out.radiance.texels[i] = float(mean);
      if (c < 3)
        out.variance.texels[p * 3 + c] =
            st.frames > 1 ? float(std::max(0.0, (st.sum_sq[i] - n * mean * mean) / (n - 1.0)) / n) : 0.0f;
    }
  if (!st.aa_samples.empty()) {
    out.aa_samples = ImageF(settings.width, settings.height, 1);
    for (size_t i = 0; i < st.aa_samples.size(); ++i) out.aa_samples->texels[i] = float(st.aa_samples[i]);
  }
  return out;
}

std::string accumulation_key(const FrameSettings& s) {
  const auto v3 = [](const glm::vec3& v) { return fmt::format("{:a},{:a},{:a}", v.x, v.y, v.z); };
  const auto opt = [](const std::optional<bool>& b) { return b ? (*b ? "1" : "0") : "-"; };
  const std::string offset = s.base_offset ? fmt::format("{:a},{:a}", s.base_offset->x, s.base_offset->y) : "-";
  return fmt::format(
      "size {}x{} eye {} target {} up {} yfov {:a} env {:a} x{:a} shading {} cosine {} specular {} shadows {} "
      "traced {:a} samples {} seed {} fallback {} trace_all {} exact {} specular_sampling {} uniform {} deferred {} "
      "tiles {} aa {} S {} aa_frame {} aa_indirect {} thresholds {:a},{:a},{:a} background {} offset {} denoise {} {} {}",
      s.width, s.height, v3(s.camera.eye), v3(s.camera.target), v3(s.camera.up), s.camera.yfov_deg,
      s.env_rotation_deg, s.env_intensity, int(s.shading), uint32_t(s.cosine), opt(s.specular), s.shadows,
      s.traced_shadow_sharpness, s.samples, s.seed, s.fallback, s.trace_all, s.exact_interpolation,
      s.specular_sampling, s.uniform_hemisphere, s.deferred_fallback, s.screen_tiles, int(s.aa), s.pixel_samples,
      s.aa_frame, s.aa_indirect_samples, s.aa_normal_cos, s.aa_plane_distance, s.aa_contrast, s.background, offset,
      s.denoise_iterations, s.denoise_luminance, s.denoise_frames);
}

}  // namespace sgb
