#pragma once
// One frame of the renderer as a render graph. With a scene: primary visibility ("gbuffer", which
// also writes the environment where nothing is hit); without one: the environment seen by the
// camera ("env-background"). Then an optional tone-mapped preview ("tonemap-preview") and readbacks
// of what the caller asked for (radiance, the G-buffer as AOVs). Later issues add SG direct,
// indirect gather and composite passes; outputs that are not requested are culled by the graph.
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "frame/device_scene.h"
#include "graph/graph_executor.h"
#include "passes/persistent_buffer.h"
#include "passes/indirect_pass.h"
#include "passes/sg_direct_pass.h"
#include "shared/sg_direct.h"
#include "image/environment_map.h"
#include "image/image.h"
#include "scene/bvh.h"
#include "scene/camera.h"
#include "scene/scene.h"

namespace sgb {

// What the frame shades on geometry: nothing (the G-buffer's black, issue 3) or SG direct light
// (issue 6: set_light_lobes first; shadows need set_visibility).
// Indirect and Combined (issue 7) also need set_distance_maps: the radiance is then
// the one-bounce indirect light alone, or direct + indirect.
enum class Shading { None, Direct, Indirect, Combined };

// Antialiasing (issue 24; passes/antialias_pass.h): none (one sample per pixel), S sub-samples
// for every pixel, or S for the pixels that differ from a neighbour (silhouettes, creases, shadow
// edges) and 1 elsewhere. A pixel's sub-samples are averaged (box filter).
enum class Antialiasing { Off, Uniform, Adaptive };
const char* to_string(Antialiasing aa);
Antialiasing parse_antialiasing(const std::string& name);  // throws sgb::InputError

// A material whose specular lobe the direct pass evaluates as an SG (warped GGX NDF): roughness
// below this, or any metallic. Rougher dielectrics get their specular term from the exact BRDF at
// each light lobe's centre (cheap, and accurate where the BRDF is smooth across a lobe), so a scene
// without glossy materials does no SG specular work and writes no specular lobe.
inline constexpr float kGlossyRoughness = SGB_GLOSSY_ROUGHNESS;
bool is_glossy(const Material& material);

// render --sun-shadows traced: lobes this sharp (an angular radius of about 1.8 degrees) and
// sharper get traced shadows.
inline constexpr float kTracedSunSharpness = 1000.0f;

struct FrameSettings {
  uint32_t width = 512;
  uint32_t height = 384;
  Camera camera;
  float env_rotation_deg = 0.0f;
  float env_intensity = 1.0f;
  float exposure_ev = 0.0f;
  bool read_radiance = true;  // read the linear radiance back (for the EXR)
  bool read_preview = false;  // tone-map and read the 8-bit preview back (for a PNG)
  bool read_aovs = false;     // read the G-buffer back as AOV channels (needs a scene)
  bool dump_graph = false;    // fill FrameResult::graph_dump and graph_dot (not free: off when timing)
  Shading shading = Shading::None;
  passes::CosineMode cosine = passes::CosineMode::Accurate;
  std::optional<bool> specular;  // unset: when some material is glossy (is_glossy)
  bool shadows = true;           // with a visibility set; false: unshadowed direct light
  // > 0: environment lobes at least this sharp (a sun) are shadowed by one BVH ray per pixel
  // instead of the bake's per-vertex visibility (render --sun-shadows traced: kTracedSunSharpness).
  float traced_shadow_sharpness = 0.0f;
  bool read_direct_aovs = false; // read the direct pass's images back (direct_aov_channel_names)
  uint32_t samples = 16;         // indirect: N_s per pixel
  bool read_indirect_aovs = false;  // indirect: read direct, indirect and the fallback share back
  uint32_t seed = 1;             // indirect: the sample sequence
  bool fallback = true;          // indirect: trace and shade in object space what the screen lacks (false: paper mode)
  bool trace_all = false;        // indirect: every sample's hit from the BVH (separates the maps' error from the screen's)
  bool exact_interpolation = false;  // indirect: the exact variant (each vertex's map in its own frame)
  bool specular_sampling = true;     // indirect: glossy materials also sample their SG lobe (false: a check)
  bool uniform_hemisphere = false;   // indirect: uniform hemisphere sampling (the paper's) instead of cosine-weighted
  bool deferred_fallback = true;     // indirect: the fallback's rays in their own pass (N_s <= 32), else in place
  // sun-shadow, sg-direct and indirect-gather shade only the screen tiles the scene's geometry may
  // cover (passes/screen_tiles.h; the others get the background's outputs). false: every tile, the
  // same image (a check).
  bool screen_tiles = true;
  // Antialiasing: the base sample of every pixel, then (S > 1, not Off) the sub-samples 1 .. S-1
  // of the tiles that need them. Positions (core/pixel_samples.h centred_pixel_sample): frame f's S
  // samples are the points f S .. f S + S - 1 of the (0,2)-sequence, moved by half a stratum (for
  // S a power of two: frame 0's are the strata centres of a (0, m, 2)-net, centred on the pixel;
  // one point in each of the S strata of every shape), sub-sample i at point f S + (j + i) mod S
  // with j = (j_0 + f) mod S, j_0 frame 0's point nearest the centre: the base sample (all a flat
  // pixel gets, and all the indirect light a pixel gets when the sub-samples reuse it) starts near
  // the centre and over frames visits every stratum. The pixel centre instead when aa is Off and jitter false.
  Antialiasing aa = Antialiasing::Off;
  uint32_t pixel_samples = 4;      // S, at most SGB_AA_MAX_SAMPLES
  bool jitter = false;             // aa Off: the base sample at its sequence point, not the centre
  uint32_t aa_frame = 0;           // this frame's index in an accumulation (render --accumulate)
  // Indirect light of each sub-sample: 0 reuses the base sample's (the sub-samples shade direct
  // light only), N > 0 gathers N samples each.
  uint32_t aa_indirect_samples = 0;
  float aa_normal_cos = 0.95f, aa_plane_distance = 0.02f, aa_contrast = 0.75f;  // aa-classify's thresholds
  bool read_aa_samples = false;    // read each pixel's sub-sample count back (FrameResult::aa_samples)
  bool background = true;          // false: black where primary rays escape, alpha = the covered share
  std::optional<glm::vec2> base_offset;  // set: the base sample's offset from the centre (pixels), whatever aa says (checks)
  // The indirect light's denoiser (passes/denoise_pass.h): a-trous iterations over the base
  // sample's gathered indirect light (0: off); with the variance-guided luminance weight.
  uint32_t denoise_iterations = 0;
  bool denoise_luminance = true;
  // In an accumulation (render_accumulated), only frames 0 .. denoise_frames - 1 are denoised (0:
  // every frame): the filter's bias then weighs denoise_frames / N in the mean of N frames and
  // fades, while the first frames keep its lower noise. By frame index, so any split agrees.
  uint32_t denoise_frames = 0;
};

// The base sample's offset from the pixel centre (in pixels) for these settings.
glm::vec2 base_pixel_offset(const FrameSettings& settings);

struct FrameResult {
  std::optional<ImageF> radiance;            // RGBA, linear
  std::optional<std::vector<uint8_t>> preview_rgba8;
  std::optional<ImageF> aovs;                // channels named by aov_channel_names()
  std::optional<ImageF> direct_aovs;         // channels named by direct_aov_channel_names()
  std::optional<ImageF> indirect_aovs;       // channels named by indirect_aov_channel_names()
  std::optional<ImageF> aa_samples;          // 1 channel: each pixel's sub-sample count (read_aa_samples)
  bool specular = false;                     // the direct pass evaluated specular lobes
  bool shadowed = false;                     // the direct pass read the bake's visibility
  graph::ExecutionReport report;
  std::string graph_dump;                    // the compiled graph, text (FrameSettings::dump_graph)
  std::string graph_dot;                     // the same, Graphviz
};

// The G-buffer as EXR channels ("layer.channel"): world position P.XYZ, shading normal N.XYZ,
// geometric normal Ng.XYZ (both facing the camera), view depth Z, albedo.RGB (base colour),
// triangle_id and material_id (-1 where nothing was hit; exact below 2^24), barycentrics bary.UV.
// Misses are 0 except the ids.
const std::vector<std::string>& aov_channel_names();
// The index of an AOV channel by name; throws sgb::Error for a name that is not one.
uint32_t aov_channel(std::string_view name);
// The direct pass's images as EXR channels: diffuse.RGB (diffuse direct radiance),
// specLobe.XYZ + specLobe.sharpness (the GGX NDF as an SG: axis, 2 / alpha^2), specColor.RGB (F0)
// + specColor.amplitude (1 / (pi alpha^2)); zeros where nothing was hit or without specular.
const std::vector<std::string>& direct_aov_channel_names();
// The indirect pass's layers: direct.RGB (total direct radiance), indirect.RGB, and fallback: the
// share of a pixel's samples that fell back to object space (with the fallback) or were lost on
// screen (paper mode).
const std::vector<std::string>& indirect_aov_channel_names();

class FrameRenderer;

// Progressive stills (render --accumulate): frames 0 .. N-1 of an accumulation, frame f with
// aa_frame = settings.aa_frame + f (new sub-pixel positions; the base sample jittered even with
// antialiasing off) and a new indirect sample sequence (seed + f), averaged in double precision in
// frame order, so the same settings give the same image bit for bit, however the frames are split
// between runs (AccumulationState).
//
// What an accumulation has summed so far (double sums in frame order): render_accumulated goes on
// from it with frame `frames`, so N frames in one run and k frames, then N - k resumed, give the
// same radiance, variance and sub-sample counts.
struct AccumulationState {
  uint32_t width = 0, height = 0, channels = 0;
  uint32_t frames = 0;
  double gpu_ms = 0.0;                // the GPU time of all its frames
  std::vector<double> sum, sum_sq;    // per texel (width * height * channels)
  std::vector<double> aa_samples;     // per pixel; empty without read_aa_samples
};
struct AccumulatedFrame {
  FrameResult first;         // this run's first frame's result (its AOVs, report, preview)
  ImageF radiance;           // RGBA: the mean over the frames
  ImageF variance;           // RGB: the variance of that mean (sample variance / N; 0 for one frame)
  std::optional<ImageF> aa_samples;  // the sub-samples each pixel got over all frames (read_aa_samples)
  uint32_t frames = 0;       // all frames, resumed ones included
  uint32_t rendered = 0;     // the frames this run rendered
  double seconds = 0.0;      // wall time of this run's renders
  double gpu_ms = 0.0;       // the passes' GPU time of all frames (resumed ones included)
  AccumulationState state;   // to resume from
};
// Renders frames until there are `frames` (> 0) in all, or while this run's frames' GPU time (their
// passes' timestamps: what a frame costs once the pipelines are compiled) stays under
// `time_budget_s` (> 0; at least one frame, at most up to `frames` when that is > 0 too). `resume`:
// the state of an earlier run with the same settings to go on from (its size must match; at least
// one more frame is rendered). `stop`: asked after each frame; true ends the accumulation there.
AccumulatedFrame render_accumulated(FrameRenderer& renderer, const FrameSettings& settings, uint32_t frames,
                                    double time_budget_s = 0.0, const AccumulationState* resume = nullptr,
                                    const std::function<bool()>& stop = {});
// The settings an accumulation's frames depend on, as text: a resumed accumulation must match it.
std::string accumulation_key(const FrameSettings& settings);

class FrameRenderer {
 public:
  explicit FrameRenderer(vk::Context& context, const graph::ExecutorOptions& options = {});
  ~FrameRenderer();

  // Uploads the map (through a graph: staging buffer -> device buffer); replaces any previous one.
  void set_environment(const EnvironmentMap& map);
  // Builds the scene's BVH and uploads both; replaces any previous scene. Without a scene (or with
  // an empty one) frames show the environment only.
  void set_scene(const Scene& scene, const BvhBuildOptions& bvh_options = {});
  const BvhStats* bvh_stats() const { return scene_ ? &bvh_stats_ : nullptr; }
  // The BVH's top boxes, which hold every triangle (FrameSettings::screen_tiles).
  std::span<const std::pair<glm::vec3, glm::vec3>> geometry_boxes() const { return geometry_boxes_; }
  FrameResult render(const FrameSettings& settings);

  // The environment as SG lobes (axes in the map's frame; frames apply the rotation; uploaded sharpest first; the cosine
  // constants are computed here, whatever the caller put there). Replaces any previous set.
  // Throws sgb::InputError for no lobes or non-finite values.
  void set_light_lobes(std::span<const gpu::SgLightLobe> lobes);
  // The bake's visibility PCA (bake/bake_service.h VisibilityBake): R_v, N_V, mean (T_v),
  // eigenvectors (N_V x T_v, row-major) and coefficients (V x N_V, V = the scene's vertices).
  // Throws sgb::InputError when the sizes do not match the scene.
  void set_visibility(uint32_t resolution, uint32_t terms, std::span<const float> mean, std::span<const float> eigenvectors,
                      std::span<const float> coefficients);
  // The bake's distance maps (bake/bake_service.h BakeOutputs): R, N_D, the encoding's scale s,
  // mean (T), eigenvectors (N_D x T, row-major) and coefficients (V x N_D). Throws sgb::InputError
  // when the sizes do not match the scene.
  void set_distance_maps(uint32_t resolution, uint32_t terms, float distance_scale, std::span<const float> mean,
                         std::span<const float> eigenvectors, std::span<const float> coefficients);

  vk::Context& context() { return context_; }
  vk::PipelineCache& pipelines() { return pipelines_; }

 private:
  vk::Context& context_;
  vk::Allocator allocator_;
  vk::PipelineCache pipelines_;
  graph::GraphExecutor executor_;
  std::unique_ptr<passes::PersistentBuffer> env_texels_;
  uint32_t env_width_ = 0;
  uint32_t env_height_ = 0;
  std::unique_ptr<DeviceScene> scene_;
  BvhStats bvh_stats_;
  std::vector<glm::vec3> base_colors_;  // per material, for the albedo AOV
  uint32_t vertex_count_ = 0;
  bool any_glossy_ = false;
  std::vector<std::pair<glm::vec3, glm::vec3>> geometry_boxes_;  // the BVH's top boxes (FrameSettings::screen_tiles)
  std::unique_ptr<passes::PersistentBuffer> lobes_, cosine_lut_;
  std::vector<float> lobe_sharpness_;  // the uploaded lobes' (sorted, sharpest first)
  uint32_t lobe_count_ = 0;
  std::unique_ptr<passes::PersistentBuffer> vis_mean_, vis_basis_, vis_coefficients_, dummy_;
  std::unique_ptr<passes::PersistentBuffer> map_rows_, map_coefficients_;
  uint32_t map_resolution_ = 0, map_terms_ = 0;
  float map_scale_ = 0.0f, map_miss_below_ = 0.0f, scene_diagonal_ = 0.0f;
  uint32_t vis_resolution_ = 0, vis_terms_ = 0;
  // The vertex-visibility table, kept while the lobes, the visibility and the rotation stay.
  std::unique_ptr<passes::PersistentBuffer> vis_table_, vis_irradiance_;
  // What the table (and the per-vertex irradiance) holds; empty: nothing valid yet. Set only once a
  // graph that ran the vertex-visibility pass has executed.
  struct VisTableKey {
    float rotation_deg = 0.0f;
    bool lobe_axis = false;  // the SSDF at the lobe axes too (serves frames with and without specular)
    passes::CosineMode cosine = passes::CosineMode::Accurate;  // of the irradiance
  };
  std::optional<VisTableKey> vis_table_key_;
};

}  // namespace sgb
