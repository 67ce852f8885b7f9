// bench_direct: the SG direct pass against the reference tracer's converged direct-only image
// (issue 6's checks). For each environment map (the paper scene's camera and materials, the
// manifest's rotation and intensity): the truth (reference --mode direct, cached), then the SG
// direct frame for each K and cosine mode, measured on the pixels that show geometry (relMSE, mean
// relative error) and on all pixels; the SG frame's time; and the reference's own error at that
// time (its snapshots at 1, 2, 4, ... spp, interpolated in log-log) and the time it needs to reach
// the SG frame's error. With --timing, per-pass times of the direct frame at --timing-size,
// median of --frames frames. Prints markdown tables; --csv writes the rows.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>

#include "bake/bake_service.h"
#include "bake_progress.h"
#include "core/error.h"
#include "image/environment_map.h"
#include "image/metrics.h"
#include "lighting/gpu_lobes.h"
#include "reference_common.h"

namespace fs = std::filesystem;
using namespace sgb;

namespace {

struct CurvePoint {
  double time_ms, rel_mse;
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"sgbounce benchmark: the SG direct pass against the reference tracer's converged direct light",
               "bench_direct"};
  std::string scene = SGB_DEFAULT_SCENE;
  std::string csv_path, cache_dir, bake_cache = bake::default_bake_cache_dir(), env_cache = default_env_fit_cache_dir();
  std::vector<std::string> maps = {"rooitou_park_1k.hdr", "kloofendal_overcast_1k.hdr", "st_fagans_interior_1k.hdr"};
  std::vector<uint32_t> lobe_counts = {16, 32, 64};
  uint32_t width = 256, height = 192, truth_spp = 1024, curve_spp = 64;
  uint32_t bake_resolution = 128, bake_terms = 48, visibility_resolution = 0;
  bool timing = false, traced = false;
  uint32_t timing_size = 512, frames = 5, timing_lobes = 64;
  app.add_option("--scene,-s", scene, "scene manifest")->capture_default_str();
  app.add_option("--maps", maps, "environment maps (files in the manifest's folder or paths)")->capture_default_str();
  app.add_option("--lobes", lobe_counts, "K values")->capture_default_str();
  app.add_option("--width,-W", width, "image width")->check(CLI::Range(1u, kMaxImageSide))->capture_default_str();
  app.add_option("--height,-H", height, "image height")->check(CLI::Range(1u, kMaxImageSide))->capture_default_str();
  app.add_option("--truth-spp", truth_spp, "samples of the converged truth (cached)")->capture_default_str();
  app.add_option("--curve-spp", curve_spp, "last point of the reference's equal-time curve")->capture_default_str();
  app.add_option("--bake-resolution", bake_resolution, "map resolution R of the bake")->capture_default_str();
  app.add_option("--bake-terms", bake_terms, "N_D of the bake")->capture_default_str();
  app.add_option("--visibility-resolution", visibility_resolution, "R_v of the bake (0: min(32, R))")->capture_default_str();
  app.add_option("--bake-cache", bake_cache, "bake cache folder")->capture_default_str();
  app.add_option("--env-cache", env_cache, "environment fit cache folder")->capture_default_str();
  app.add_option("--cache-dir", cache_dir, "reference cache (default as for `reference`)");
  app.add_option("--csv", csv_path, "also write the rows as CSV");
  app.add_flag("--traced-sun", traced, "shadow lobes of sharpness >= 1000 by a ray per pixel (render --sun-shadows traced)");
  app.add_flag("--timing", timing, "also time the direct frame per pass at --timing-size");
  app.add_option("--timing-size", timing_size, "square image side for --timing")->capture_default_str();
  app.add_option("--frames", frames, "frames timed (median)")->check(CLI::Range(1u, 1000u))->capture_default_str();
  app.add_option("--timing-lobes", timing_lobes, "K for --timing")->capture_default_str();
  tools::DeviceFlags device;
  tools::add_device_flags(app, device);
  app.set_version_flag("--version", SGB_VERSION);

  return tools::run(app, argc, argv, [&]() -> int {
    tools::LoadedScene loaded = tools::load_scene_and_environment(scene, width, height);
    if (!loaded.scene) throw InputError(fmt::format("{}: bench_direct needs a scene with geometry", scene));
    const SceneManifest& m = loaded.manifest;
    vk::Context context(tools::context_options(device));

    bake::BakeSettings bs;
    bs.maps.resolution = bake_resolution;
    bs.terms = bake_terms;
    bs.visibility_resolution = visibility_resolution;
    bs.use_device = context.device_info().type != VK_PHYSICAL_DEVICE_TYPE_CPU;
    bs = bake::resolve_settings(*loaded.scene, bs);
    const bake::BakeCache bcache(bake_cache);
    tools::BakeProgressLine progress_line;
    bool bake_hit = false;
    const bake::BakeOutputs baked = bake::load_or_bake(bcache, *loaded.scene, &context, bs, progress_line.callback(), &bake_hit);
    fmt::print("bench_direct: scene '{}', {}x{}, device {}; bake {} (R {}, R_v {}, N_V {})\n", m.name, width, height,
               context.device_info().name, bake_hit ? "from the cache" : "baked", bake_resolution,
               baked.visibility.resolution, baked.visibility.terms);

    FrameRenderer renderer(context);
    renderer.set_scene(*loaded.scene);
    renderer.set_visibility(baked.visibility.resolution, baked.visibility.terms, baked.visibility.mean,
                            baked.visibility.eigenvectors, baked.visibility.coefficients);
    const reference::ReferenceCache rcache(cache_dir.empty() ? reference::default_cache_dir() : cache_dir);
    const EnvFitCache fcache(env_cache);

    std::ofstream csv;
    if (!csv_path.empty()) {
      if (fs::path(csv_path).has_parent_path()) fs::create_directories(fs::path(csv_path).parent_path());
      csv.open(csv_path);
      csv << "map,lobes,cosine,relmse_surfaces,mean_rel_surfaces,relmse_all,mean_rel_all,fit_error,energy_error,frame_ms,"
             "direct_ms,reference_relmse_at_frame_time,reference_ms_to_our_error,truth_spp,truth_noise\n";
    }
    fmt::print("\n| map | K | cosine | relMSE (surfaces) | mean rel. error (surfaces) | relMSE (all) | env fit error | "
               "frame ms | reference relMSE at that time | reference time to our relMSE |\n"
               "|---|---|---|---|---|---|---|---|---|---|\n");
    for (const std::string& map_name : maps) {
      fs::path map_path = map_name;
      if (!fs::exists(map_path)) map_path = fs::path(m.source).parent_path() / map_name;
      loaded.environment = load_environment_map(map_path.string());
      renderer.set_environment(loaded.environment);
      const auto tracer = tools::make_tracer(loaded);
      const reference::CacheInputs inputs = tools::cache_inputs(loaded);
      reference::ReferenceSettings st;
      st.width = width;
      st.height = height;
      st.mode = reference::Mode::Direct;
      st.spp = truth_spp;
      st.seed = 0x5eed7247ull;
      st.on_progress = tools::terminal_progress("truth " + map_path.filename().string());
      const reference::ReferenceImage truth =
          reference::render_cached(*tracer, inputs, st, &rcache, m.name + "-" + map_path.stem().string());
      const double truth_noise = tools::truth_relmse_noise(truth);  // added to every measurement
      // The reference's own curve (surfaces), for the equal-time comparison.
      std::vector<CurvePoint> curve;
      st.spp = curve_spp;
      st.seed = 1;
      st.snapshots.clear();
      for (uint32_t s = 1; s <= curve_spp; s *= 2) st.snapshots.push_back(s);
      st.on_progress = {};
      st.on_snapshot = [&](const reference::ReferenceImage& img) {
        curve.push_back({img.time_ms, compare_images(img.radiance, truth.radiance, &truth.coverage).total.rel_mse});
      };
      tracer->render(st);
      st.on_snapshot = {};

      for (uint32_t k : lobe_counts) {
        EnvFitSettings fs_settings;
        fs_settings.lobes = k;
        const EnvFit fit = fcache.load_or_fit(loaded.environment, fs_settings);
        renderer.set_light_lobes(gpu_light_lobes(fit.lobes));
        for (passes::CosineMode cosine : {passes::CosineMode::Paper, passes::CosineMode::Accurate}) {
          FrameSettings fsx = tools::frame_settings(loaded);
          fsx.shading = Shading::Direct;
          fsx.cosine = cosine;
          if (traced) fsx.traced_shadow_sharpness = kTracedSunSharpness;
          // Warm up (pipeline compiles, the vertex-visibility table), then time one frame.
          renderer.render(fsx);
          FrameResult frame = renderer.render(fsx);
          double direct_ms = 0.0;
          for (const graph::PassTiming& t : frame.report.passes)
            if (t.name == "sg-direct" || t.name == "vertex-visibility") direct_ms += t.gpu_ms;
          const ImageF image = tools::rgb_of(*frame.radiance);
          const ImageMetrics surf = compare_images(image, truth.radiance, &truth.coverage);
          const ImageMetrics all = compare_images(image, truth.radiance);
          const double frame_ms = frame.report.gpu_total_ms;
          const double ref_err = tools::error_at_time(curve, frame_ms);
          const double ref_time = tools::time_for_error(curve, surf.total.rel_mse);
          fmt::print("| {} | {} | {} | {:.4f} | {:.4f} | {:.4f} | {:.3f} | {:.1f} | {:.4f} | {} |\n", map_path.filename().string(), k,
                     passes::to_string(cosine), surf.total.rel_mse, surf.total.mean_rel_error, all.total.rel_mse,
                     fit.fit_error, frame_ms, ref_err,
                     ref_time < 0 ? fmt::format("> {:.0f} ms ({} spp)", curve.back().time_ms, curve_spp)
                                  : fmt::format("{:.0f} ms", ref_time));
          if (csv.is_open())
            csv << fmt::format("{},{},{},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.3f},{:.3f},{:.6e},{:.3f},{},{:.3e}\n",
                               map_path.filename().string(), k, passes::to_string(cosine), surf.total.rel_mse,
                               surf.total.mean_rel_error, all.total.rel_mse, all.total.mean_rel_error, fit.fit_error,
                               fit.energy_error, frame_ms, direct_ms, ref_err, ref_time, truth.spp, truth_noise);
        }
      }
      fmt::print("|  | truth: {} spp, its noise adds relMSE ~{:.1e}; reference at 1 spp: {:.0f} ms, relMSE {:.4f} |||||||||\n",
                 truth.spp, truth_noise, curve.front().time_ms, curve.front().rel_mse);
    }

    if (timing) {
      loaded = tools::load_scene_and_environment(scene, timing_size, timing_size);
      renderer.set_environment(loaded.environment);
      EnvFitSettings fs_settings;
      fs_settings.lobes = timing_lobes;
      renderer.set_light_lobes(gpu_light_lobes(fcache.load_or_fit(loaded.environment, fs_settings).lobes));
      FrameSettings fsx = tools::frame_settings(loaded);
      fsx.shading = Shading::Direct;
      if (traced) fsx.traced_shadow_sharpness = kTracedSunSharpness;
      std::map<std::string, std::vector<double>> per_pass;
      std::vector<double> totals;
      renderer.render(fsx);  // warm-up: compiles, and the vertex-visibility table
      fmt::print("\nvertex-visibility (once per scene, bake, lobes and rotation) in the warm-up frame; then {} frames\n",
                 frames);
      for (uint32_t f = 0; f < frames; ++f) {
        FrameResult r = renderer.render(fsx);
        for (const graph::PassTiming& t : r.report.passes) per_pass[t.name].push_back(t.gpu_ms);
        totals.push_back(r.report.gpu_total_ms);
      }
      const auto median = [](std::vector<double> v) {
        std::sort(v.begin(), v.end());
        return v[v.size() / 2];
      };
      fmt::print("\n| pass ({}x{}, K {}) | median ms |\n|---|---|\n", timing_size, timing_size, timing_lobes);
      for (auto& [name, v] : per_pass) fmt::print("| {} | {:.2f} |\n", name, median(v));
      fmt::print("| frame (GPU total) | {:.2f} |\n", median(totals));
    }
    return 0;
  });
}
