#pragma once
// What `render` and `time` share for the shaded frame (issues 6 and 7): the flags (--mode, --lobes,
// --cosine, --specular, --bake*, --env-cache), their checks before any work, and the set-up of a
// FrameRenderer: the environment fitted as SG lobes (cached) and the bake's visibility (loaded
// from the bake cache or baked into it, with a progress line).
#include <fmt/format.h>

#include <optional>
#include <string>

#include "bake/bake_service.h"
#include "bake_progress.h"
#include "core/error.h"
#include "frame/frame.h"
#include "lighting/gpu_lobes.h"
#include "tool_common.h"

namespace sgb::tools {

struct DirectFlags {
  std::string mode = "combined";    // combined (direct + indirect) | direct | indirect | gbuffer
  uint32_t samples = 16;
  std::string hemisphere = "cosine";  // cosine | uniform (the indirect samples' distribution)
  std::string fallback = "on";      // on | off (paper mode)
  bool trace_all = false;
  std::string interpolation = "fast";  // fast | exact
  uint32_t lobes = 32;
  std::string cosine = "accurate";  // paper | accurate
  std::string specular = "auto";    // auto | on | off
  std::string sun_shadows = "traced";  // traced | baked
  std::string bake_mode = "auto";   // auto | on | off
  std::string bake_cache = bake::default_bake_cache_dir();
  uint32_t bake_resolution = 128, bake_terms = 48, visibility_resolution = 0;
  std::string env_cache = default_env_fit_cache_dir();
  std::string aa = "adaptive";      // off | uniform | adaptive (FrameSettings::aa)
  uint32_t pixel_samples = 4;       // S: the most sub-samples a pixel gets
  uint32_t aa_indirect_samples = 0; // N_s of each sub-sample (0: the base sample's indirect light)
  float aa_contrast = FrameSettings{}.aa_contrast;  // aa-classify's thresholds (FrameSettings::aa_*)
  float aa_normal_cos = FrameSettings{}.aa_normal_cos;
  float aa_plane_distance = FrameSettings{}.aa_plane_distance;
  bool no_background = false;
  std::string denoise = "on";       // on | off: the indirect light's denoiser (FrameSettings::denoise_iterations)
  uint32_t denoise_iterations = 2;  // its a-trous iterations when on
  std::string denoise_weights = "geometry";  // geometry | luminance (FrameSettings::denoise_luminance)
  uint32_t denoise_frames = 8;      // accumulations: the frames denoised (FrameSettings::denoise_frames; 0: all)
  uint32_t seed = 1;                // the indirect samples' sequence
};

inline void add_direct_flags(CLI::App& app, DirectFlags& f) {
  app.add_option("--mode", f.mode,
                 "combined: SG direct light plus one-bounce indirect light; direct: SG direct light only; indirect: "
                 "the one-bounce indirect light alone; gbuffer: the unshaded G-buffer (radiance 0 on geometry)")
      ->check(CLI::IsMember({"direct", "gbuffer", "indirect", "combined"}))
      ->capture_default_str();
  app.add_option("--samples", f.samples, "indirect samples per pixel N_s")->check(CLI::Range(1u, 4096u))->capture_default_str();
  app.add_option("--hemisphere", f.hemisphere,
                 "indirect sample directions: cosine (cosine-weighted, stratified) or uniform (the paper's choice; "
                 "noisier)")
      ->check(CLI::IsMember({"cosine", "uniform"}))
      ->capture_default_str();
  app.add_option("--fallback", f.fallback,
                 "indirect samples the screen lacks: on (traced and shaded in object space) or off (dropped: paper mode)")
      ->check(CLI::IsMember({"on", "off"}))
      ->capture_default_str();
  app.add_option("--interpolation", f.interpolation,
                 "indirect hit distances: fast (coefficients interpolated once per pixel) or exact (each vertex's map "
                 "in its own frame, three reconstructions per sample)")
      ->check(CLI::IsMember({"fast", "exact"}))
      ->capture_default_str();
  app.add_flag("--trace-all", f.trace_all, "indirect: every sample's hit from the BVH instead of the distance maps (a check)");
  app.add_option("--lobes", f.lobes, "environment SG lobes K")->check(CLI::Range(1u, 1024u))->capture_default_str();
  app.add_option("--cosine", f.cosine,
                 "clamped cosine: paper (one SG, Wang et al.; leaks light from below the horizon) or accurate")
      ->check(CLI::IsMember({"paper", "accurate"}))
      ->capture_default_str();
  app.add_option("--specular", f.specular, "GGX specular lobes: auto (when a material is glossy), on, off")
      ->check(CLI::IsMember({"auto", "on", "off"}))
      ->capture_default_str();
  app.add_option("--sun-shadows", f.sun_shadows,
                 "shadows of the sharpest lobes (sharpness >= 1000, a sun): traced (one BVH ray per pixel and sharp "
                 "lobe; 34x lower relMSE under rooitou_park_1k.hdr) or baked (the bake's per-vertex visibility, as "
                 "every other lobe: the paper's method)")
      ->check(CLI::IsMember({"baked", "traced"}))
      ->capture_default_str();
  app.add_option("--bake", f.bake_mode,
                 "on: load the scene's bake from the cache, baking it when missing; off: never (direct light "
                 "unshadowed); auto: when a pass reads it (--mode direct, indirect or combined)")
      ->check(CLI::IsMember({"auto", "on", "off"}))
      ->capture_default_str();
  app.add_option("--bake-cache", f.bake_cache, "bake cache folder (the one `bake --cache` fills)")->capture_default_str();
  app.add_option("--bake-resolution", f.bake_resolution, "map resolution R of the bake")
      ->check(CLI::Range(1u, 1024u))
      ->capture_default_str();
  app.add_option("--bake-terms", f.bake_terms, "N_D of the bake")->check(CLI::Range(1u, 4096u))->capture_default_str();
  app.add_option("--visibility-resolution", f.visibility_resolution,
                 "R_v of the bake's visibility (dividing R; 0: min(32, R))")
      ->capture_default_str();
  app.add_option("--env-cache", f.env_cache, "cache folder of environment SG fits")->capture_default_str();
  app.add_option("--aa", f.aa,
                 "antialiasing: adaptive (S sub-samples for the pixels that differ from a neighbour: silhouettes, "
                 "creases, shadow edges; 1 elsewhere), uniform (S everywhere) or off (one sample at each pixel's centre)")
      ->check(CLI::IsMember({"off", "uniform", "adaptive"}))
      ->capture_default_str();
  app.add_option("--pixel-samples", f.pixel_samples, "S: the most sub-pixel samples a pixel gets (box filter)")
      ->check(CLI::Range(1u, 64u))
      ->capture_default_str();
  app.add_option("--aa-indirect-samples", f.aa_indirect_samples,
                 "indirect samples each antialiasing sub-sample gathers (default 0: the sub-samples shade direct light "
                 "and the pixel keeps its base sample's indirect light)")
      ->check(CLI::Range(0u, 4096u))
      ->capture_default_str();
  app.add_option("--aa-contrast", f.aa_contrast,
                 "adaptive antialiasing: a pixel whose direct light's luminance differs from a neighbour's by more than "
                 "this share of their mean gets S")
      ->check(CLI::Range(0.0f, 100.0f))
      ->capture_default_str();
  app.add_option("--aa-normal-cos", f.aa_normal_cos,
                 "adaptive antialiasing: neighbours whose shading normals' cosine is below this differ")
      ->check(CLI::Range(-1.0f, 1.0f))
      ->capture_default_str();
  app.add_option("--aa-plane-distance", f.aa_plane_distance,
                 "adaptive antialiasing: a neighbour further off the pixel's tangent plane than this share of its depth "
                 "differs")
      ->check(CLI::Range(0.0f, 100.0f))
      ->capture_default_str();
  app.add_option("--seed", f.seed, "seed of the indirect samples (the same seed gives the same image)")->capture_default_str();
  app.add_option("--denoise", f.denoise,
                 "filter the gathered indirect light (a-trous, guided by the G-buffer's normals and positions and by its "
                 "luminance's variance; demodulated by the base colour): on or off")
      ->check(CLI::IsMember({"on", "off"}))
      ->capture_default_str();
  app.add_option("--denoise-iterations", f.denoise_iterations, "a-trous iterations of the denoiser (taps 1, 2, 4, ... pixels apart)")
      ->check(CLI::Range(1u, 6u))
      ->capture_default_str();
  app.add_option("--denoise-weights", f.denoise_weights,
                 "the denoiser's edge-stopping weights: geometry (normals, planes) or luminance (those and the variance-"
                 "guided luminance)")
      ->check(CLI::IsMember({"geometry", "luminance"}))
      ->capture_default_str();
  app.add_option("--denoise-frames", f.denoise_frames,
                 "progressive stills: denoise only the first N frames, so that the filter's bias fades as frames "
                 "accumulate (0: every frame)")
      ->capture_default_str();
  app.add_flag("--no-background", f.no_background,
               "black where primary rays escape, alpha = the pixel's covered share (to compare with renderers that hide "
               "emitters)");
}

struct DirectSetup {
  bool direct = false;                   // the frame shades with SG direct light
  bool indirect = false;                 // and gathers indirect light (--mode indirect|combined)
  std::optional<bake::BakeOutputs> baked;
  bool needs_bake = false;               // check_direct's verdict: prepare_direct loads or bakes
  std::string bake_path;
  bool bake_hit = false;
  std::optional<EnvFit> fit;
  bool fit_hit = false;
  bake::BakeSettings bake_settings;      // resolved (when baked)
};

// Checks the flags against the scene before any work (bad settings lose nothing).
inline DirectSetup check_direct(const DirectFlags& f, const LoadedScene& loaded, const std::string& scene_arg) {
  DirectSetup d;
  d.direct = f.mode != "gbuffer" && loaded.scene && !loaded.scene->triangles.empty();
  d.indirect = d.direct && (f.mode == "indirect" || f.mode == "combined");
  if (d.indirect && f.bake_mode == "off")
    throw InputError(fmt::format("--mode {} reads the bake's distance maps: it cannot run with --bake off", f.mode));
  const bool needs_bake = f.bake_mode == "on" || (f.bake_mode == "auto" && d.direct);
  if (f.bake_mode == "on" && !loaded.scene) throw InputError(fmt::format("--bake on: {} has no geometry to bake", scene_arg));
  if (needs_bake && loaded.scene) {
    d.bake_settings.maps.resolution = f.bake_resolution;
    d.bake_settings.terms = f.bake_terms;
    d.bake_settings.visibility_resolution = f.visibility_resolution;
    d.bake_settings = bake::resolve_settings(*loaded.scene, d.bake_settings);
    d.needs_bake = true;
  }
  return d;
}

// Bakes or loads (when check_direct asked for it), fits or loads the lobes, and hands both to the
// renderer (which must have the scene).
inline void prepare_direct(DirectSetup& d, const DirectFlags& f, const LoadedScene& loaded, vk::Context& context,
                           FrameRenderer& renderer) {
  if (d.needs_bake) {
    const bake::BakeCache cache(f.bake_cache);
    d.bake_settings.use_device = context.device_info().type != VK_PHYSICAL_DEVICE_TYPE_CPU;
    d.bake_path = cache.path_for(*loaded.scene, d.bake_settings);
    BakeProgressLine progress_line;
    d.baked = bake::load_or_bake(cache, *loaded.scene, &context, d.bake_settings, progress_line.callback(), &d.bake_hit);
  }
  if (!d.direct) return;
  EnvFitSettings fit_settings;
  fit_settings.lobes = f.lobes;
  d.fit = EnvFitCache(f.env_cache).load_or_fit(loaded.environment, fit_settings, &d.fit_hit);
  renderer.set_light_lobes(gpu_light_lobes(d.fit->lobes));
  if (d.baked && d.indirect)
    renderer.set_distance_maps(d.baked->parameters.map_resolution, d.baked->terms, d.baked->parameters.distance_scale,
                               d.baked->mean, d.baked->eigenvectors, d.baked->coefficients);
  if (d.baked)
    renderer.set_visibility(d.baked->visibility.resolution, d.baked->visibility.terms, d.baked->visibility.mean,
                            d.baked->visibility.eigenvectors, d.baked->visibility.coefficients);
}

inline void apply_direct(const DirectSetup& d, const DirectFlags& f, FrameSettings& s) {
  s.aa = parse_antialiasing(f.aa);
  s.pixel_samples = f.pixel_samples;
  s.aa_indirect_samples = f.aa_indirect_samples;
  s.aa_contrast = f.aa_contrast;
  s.aa_normal_cos = f.aa_normal_cos;
  s.aa_plane_distance = f.aa_plane_distance;
  s.denoise_iterations = f.denoise == "on" ? f.denoise_iterations : 0u;
  s.denoise_luminance = f.denoise_weights == "luminance";
  s.denoise_frames = f.denoise_frames;
  s.seed = f.seed;
  s.background = !f.no_background;
  if (!d.direct) return;
  s.shading = !d.indirect ? Shading::Direct : (f.mode == "indirect" ? Shading::Indirect : Shading::Combined);
  s.samples = f.samples;
  s.fallback = f.fallback == "on";
  s.trace_all = f.trace_all;
  s.exact_interpolation = f.interpolation == "exact";
  s.uniform_hemisphere = f.hemisphere == "uniform";
  s.cosine = f.cosine == "paper" ? passes::CosineMode::Paper : passes::CosineMode::Accurate;
  if (f.specular != "auto") s.specular = f.specular == "on";
  if (f.sun_shadows == "traced") s.traced_shadow_sharpness = kTracedSunSharpness;
}

// One line for the tools' headers: the mode and the settings that shape it.
inline std::string mode_summary(const DirectSetup& d, const DirectFlags& f) {
  if (!d.direct) return "gbuffer";
  std::string line = fmt::format("{} (K {}, cosine {}, sun shadows {}, aa {}{}", f.mode, f.lobes, f.cosine, f.sun_shadows,
                                 f.aa, f.aa == "off" ? "" : fmt::format(" S {}", f.pixel_samples));
  if (d.indirect)
    line += fmt::format("; N_s {} {}, {} interpolation, fallback {}{}", f.samples, f.hemisphere, f.interpolation, f.fallback,
                        f.trace_all ? ", every sample traced" : "");
  return line + ")";
}

}  // namespace sgb::tools
