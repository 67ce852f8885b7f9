// reference: the CPU reference path tracer (Embree), the project's ground truth. Renders a scene
// in one of four modes (direct, indirect, combined, full; see engine/reference/path_tracer.h) to
// a float EXR with the estimate, its per-pixel variance and the coverage, the sample count, time
// and rays in the header. Renders with a fixed sample count are cached (engine/reference/
// reference_io.h): the same request is answered from the cache without tracing.
#include <fmt/format.h>

#include <algorithm>
#include <filesystem>
#include <thread>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "image/image_io.h"
#include "reference_common.h"

namespace fs = std::filesystem;
using namespace sgb;

int main(int argc, char** argv) {
  CLI::App app{"sgbounce reference path tracer (CPU, Embree): the ground truth every pass is measured against",
               "reference"};
  std::string scene = SGB_DEFAULT_SCENE;
  std::string environment;
  std::string out;
  std::string preview;
  std::string mode_name = "combined";
  std::string sampling_name = "mis";
  std::string cache_dir;
  uint32_t width = 0, height = 0;
  uint32_t spp = 0;
  uint32_t max_depth = 8;
  uint32_t threads = 0;
  uint64_t seed = 1;
  double time_budget = 0.0;
  bool jitter = false, pixel_centre = false, no_background = false, no_cache = false;
  app.add_option("--scene,-s,scene", scene, "scene manifest (.json) or environment map (.hdr, .exr)")->capture_default_str();
  app.add_option("--out,-o", out, "output EXR (default: out/<scene name>-reference-<mode>.exr)");
  app.add_option("--width,-W", width, "image width in pixels (default: the manifest's)")->check(CLI::Range(1u, kMaxImageSide));
  app.add_option("--height,-H", height, "image height in pixels (default: the manifest's)")->check(CLI::Range(1u, kMaxImageSide));
  app.add_option("--spp,-n", spp, "samples per pixel (default 64; with --time-budget alone: as many as fit)")
      ->check(CLI::Range(1u, 1u << 24));
  app.add_option("--mode,-m", mode_name,
                 "direct (background, seen emitters, one reflection), indirect (exactly two reflections), combined "
                 "(direct + indirect) or full (up to --max-depth reflections)")
      ->capture_default_str();
  app.add_option("--seed", seed, "random seed: the same seed gives a bit-identical image")->capture_default_str();
  app.add_option("--time-budget", time_budget, "stop after this many seconds of tracing (at a pass boundary)")
      ->check(CLI::Range(0.001, 1e7));
  app.add_option("--max-depth", max_depth, "full mode: most reflections per path")->check(CLI::Range(1u, 1024u))->capture_default_str();
  app.add_option("--sampling", sampling_name,
                 "mis (light and BRDF sampling, power heuristic), light or brdf (one technique, for checks)")
      ->capture_default_str();
  app.add_flag("--pixel-centre", pixel_centre,
               "every ray through its pixel's centre, as the renderer's --aa off G-buffer (a check; the default spreads "
               "each pixel's samples over its area, stratified: a box filter)");
  app.add_flag("--jitter", jitter, "the default (box filter over the pixel's area); accepted for old scripts")
      ->excludes("--pixel-centre");
  app.add_flag("--no-background", no_background, "leave the environment seen directly out (black where rays escape)");
  app.add_option("--threads", threads, "tracing threads (default 0: all cores)")->check(CLI::Range(0u, 1024u));
  app.add_option("--cache-dir", cache_dir, "cache of fixed-spp renders (default: $SGB_CACHE_DIR/reference, else "
                                           "~/.cache/sgbounce/reference)");
  app.add_flag("--no-cache", no_cache, "neither read nor write the cache");
  app.add_option("--preview", preview, "also write a tone-mapped PNG preview (exposure from the manifest)");
  tools::add_environment_flag(app, environment);
  app.set_version_flag("--version", SGB_VERSION);

  return tools::run(app, argc, argv, [&]() -> int {
    reference::ReferenceSettings st;
    st.mode = reference::parse_mode(mode_name);
    st.sampling = reference::parse_light_sampling(sampling_name);
    st.spp = spp ? spp : (time_budget > 0.0 ? 0 : 64);
    st.time_budget_s = time_budget;
    st.seed = seed;
    st.max_depth = max_depth;
    st.filter = pixel_centre ? reference::PixelFilter::PixelCentre : reference::PixelFilter::Box;
    st.background = !no_background;
    st.threads = threads;

    // Flags first, so that a bad one costs no scene load.
    if (!out.empty() && fs::path(out).extension() != ".exr")
      throw InputError(fmt::format("--out {}: the output must be an .exr file", out));
    if (!preview.empty() && fs::path(preview).extension() != ".png")
      throw InputError(fmt::format("--preview {}: the preview must be a .png file", preview));
    tools::LoadedScene loaded = tools::load_scene_and_environment(scene, width, height, environment);
    const SceneManifest& m = loaded.manifest;
    st.width = m.width;
    st.height = m.height;
    if (out.empty()) out = (fs::path("out") / fmt::format("{}-reference-{}.exr", m.name, mode_name)).string();
    for (const std::string& p : {out, preview})
      if (!p.empty() && fs::path(p).has_parent_path()) fs::create_directories(fs::path(p).parent_path());

    const auto tracer = tools::make_tracer(loaded);
    const reference::CacheInputs inputs = tools::cache_inputs(loaded);
    std::optional<reference::ReferenceCache> cache;
    if (!no_cache) cache.emplace(cache_dir.empty() ? reference::default_cache_dir() : cache_dir);
    st.on_progress = tools::terminal_progress("reference");
    bool hit = false;
    std::string key;
    reference::ReferenceImage image =
        reference::render_cached(*tracer, inputs, st, cache ? &*cache : nullptr, m.name, &hit, &key);

    nlohmann::json settings = {{"scene", m.source}, {"environment", m.environment_path}, {"gltf", m.gltf_path},
                               {"width", st.width}, {"height", st.height}, {"env_rotation_deg", m.env_rotation_deg},
                               {"env_intensity", m.env_intensity}};
    std::vector<ImageAttribute> extra = {ImageAttribute::string("sgbounce:version", SGB_VERSION),
                                         ImageAttribute::string("sgbounce:scene", m.name),
                                         ImageAttribute::string("sgbounce:settings", settings.dump()),
                                         ImageAttribute::integer("sgbounce:reference:cached", hit ? 1 : 0)};
    reference::write_reference_exr(out, image, st, key, extra);
    fmt::print("reference: wrote {} ({}x{}, scene '{}', mode {}, {} spp{})\n", out, st.width, st.height, m.name,
               mode_name, image.spp, hit ? ", from the cache" : "");
    if (hit) {
      fmt::print("  cached render: {} ({:.1f} s of tracing when it was made)\n", cache->path_for(key, m.name),
                 image.time_ms * 1e-3);
    } else {
      fmt::print("  traced in {:.2f} s: {} rays, {:.2f} Mrays/s on {} thread(s)\n", image.time_ms * 1e-3, image.rays,
                 image.rays_per_second() * 1e-6, st.threads ? st.threads : std::max(1u, std::thread::hardware_concurrency()));
    }
    double mean_var = 0.0, mean_rel_var = 0.0;
    for (size_t i = 0; i < image.variance.texels.size(); ++i) {
      mean_var += image.variance.texels[i];
      const double y = image.radiance.texels[i];
      mean_rel_var += image.variance.texels[i] / (y * y + 0.01);
    }
    mean_var /= double(image.variance.texels.size());
    mean_rel_var /= double(image.variance.texels.size());
    fmt::print("  noise: mean variance {:.3e}, expected relMSE of this image against the truth ~{:.3e}\n", mean_var,
               mean_rel_var);
    if (image.invalid_samples)
      fmt::print("  warning: {} non-finite sample(s) were replaced by 0\n", image.invalid_samples);
    if (!preview.empty()) {
      write_png_preview(preview, image.radiance, m.exposure_ev);
      fmt::print("reference: wrote preview {}\n", preview);
    }
    return 0;
  });
}
