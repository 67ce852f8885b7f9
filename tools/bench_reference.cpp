// bench_reference: the reference tracer's own time-vs-error curve (issue 4, item 6). Renders a
// converged truth (cached), then one progressive render whose snapshots at 1, 2, 4, ... spp are
// each what a render of that many samples gives (the tracer is counter-based), and measures each
// against the truth: relMSE, RMSE, mean relative error, max abs error, over all pixels and over
// the pixels that show geometry. Writes a CSV that the renderer's benchmark plots against, and
// prints the table, the truth's own noise and where relMSE first reaches the target.
#include <fmt/format.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <thread>

#include "core/error.h"
#include "image/metrics.h"
#include "reference_common.h"

namespace fs = std::filesystem;
using namespace sgb;

namespace {

struct Row {
  uint32_t spp;
  double time_ms;
  uint64_t rays;
  ImageMetrics all, surfaces;
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"sgbounce benchmark: the reference tracer's error against a converged truth as samples grow",
               "bench_reference"};
  std::string scene = SGB_DEFAULT_SCENE;
  std::string out = "out/reference-curve.csv";
  std::string mode_name = "direct";
  std::string cache_dir;
  uint32_t width = 256, height = 192;
  uint32_t max_spp = 1024, truth_spp = 4096;
  uint64_t seed = 1, truth_seed = 0x5eed7247ull;
  uint32_t max_depth = 8;
  double target = 0.01;
  app.add_option("--scene,-s", scene, "scene manifest")->capture_default_str();
  app.add_option("--out,-o", out, "CSV to write")->capture_default_str();
  app.add_option("--mode,-m", mode_name, "direct, indirect, combined or full")->capture_default_str();
  app.add_option("--width,-W", width, "image width")->check(CLI::Range(1u, kMaxImageSide))->capture_default_str();
  app.add_option("--height,-H", height, "image height")->check(CLI::Range(1u, kMaxImageSide))->capture_default_str();
  app.add_option("--max-spp", max_spp, "last point of the curve (rounded up to a power of two)")
      ->check(CLI::Range(1u, 1u << 20))->capture_default_str();
  app.add_option("--truth-spp", truth_spp, "samples of the converged truth (cached)")
      ->check(CLI::Range(1u, 1u << 24))->capture_default_str();
  app.add_option("--seed", seed, "seed of the measured renders")->capture_default_str();
  app.add_option("--truth-seed", truth_seed, "seed of the truth (must differ from --seed)")->capture_default_str();
  app.add_option("--max-depth", max_depth, "full mode: most reflections")->capture_default_str();
  app.add_option("--target-relmse", target, "report where relMSE first falls to this")->capture_default_str();
  app.add_option("--cache-dir", cache_dir, "reference cache (default as for `reference`)");
  app.set_version_flag("--version", SGB_VERSION);

  return tools::run(app, argc, argv, [&]() -> int {
    if (seed == truth_seed) throw InputError("--seed and --truth-seed are equal: the curve would measure the truth against itself");
    tools::LoadedScene loaded = tools::load_scene_and_environment(scene, width, height);
    const SceneManifest& m = loaded.manifest;
    if (fs::path(out).has_parent_path()) fs::create_directories(fs::path(out).parent_path());
    const auto tracer = tools::make_tracer(loaded);
    const reference::CacheInputs inputs = tools::cache_inputs(loaded);
    const reference::ReferenceCache cache(cache_dir.empty() ? reference::default_cache_dir() : cache_dir);

    reference::ReferenceSettings st;
    st.width = m.width;
    st.height = m.height;
    st.mode = reference::parse_mode(mode_name);
    st.max_depth = max_depth;
    st.spp = truth_spp;
    st.seed = truth_seed;
    st.on_progress = tools::terminal_progress("truth");
    bool hit = false;
    const reference::ReferenceImage truth = reference::render_cached(*tracer, inputs, st, &cache, m.name, &hit);
    const double truth_noise = tools::truth_relmse_noise(truth);  // added to every measurement
    fmt::print("bench_reference: scene '{}' ({}), {}x{}, mode {}, {} thread(s)\n", m.name, m.source, st.width, st.height,
               mode_name, std::thread::hardware_concurrency());
    fmt::print("  truth: {} spp, seed {}, {} ({:.1f} s of tracing, {:.2f} Mrays/s); its own noise adds relMSE ~{:.2e}\n",
               truth.spp, truth_seed, hit ? "from the cache" : "rendered", truth.time_ms * 1e-3,
               truth.rays_per_second() * 1e-6, truth_noise);

    uint32_t last = 1;
    while (last < max_spp) last *= 2;
    std::vector<uint32_t> points;
    for (uint32_t s = 1; s <= last; s *= 2) points.push_back(s);
    std::vector<Row> rows;
    st.spp = last;
    st.seed = seed;
    st.snapshots = points;
    st.on_progress = tools::terminal_progress("curve");
    st.on_snapshot = [&](const reference::ReferenceImage& img) {
      rows.push_back(Row{img.spp, img.time_ms, img.rays, compare_images(img.radiance, truth.radiance),
                         compare_images(img.radiance, truth.radiance, &truth.coverage)});
    };
    tracer->render(st);

    std::ofstream csv(out + ".tmp");
    csv << "scene,mode,width,height,spp,time_ms,rays,rays_per_second,relmse,rmse,mean_rel_error,max_abs,"
           "relmse_surfaces,rmse_surfaces,mean_rel_error_surfaces,truth_spp,truth_relmse_noise\n";
    fmt::print("\n  {:>6} {:>10} {:>9} {:>11} {:>11} {:>11} {:>11}\n", "spp", "time_ms", "Mrays/s", "relMSE",
               "relMSE_surf", "RMSE", "mean_rel");
    const Row* reached = nullptr;
    const Row* reached_surfaces = nullptr;
    for (const Row& r : rows) {
      const double mrays = r.time_ms > 0.0 ? double(r.rays) / (r.time_ms * 1e3) : 0.0;
      csv << fmt::format("{},{},{},{},{},{:.3f},{},{:.0f},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{},{:.3e}\n",
                         m.name, mode_name, st.width, st.height, r.spp, r.time_ms, r.rays, mrays * 1e6,
                         r.all.total.rel_mse, r.all.total.rmse, r.all.total.mean_rel_error, r.all.total.max_abs,
                         r.surfaces.total.rel_mse, r.surfaces.total.rmse, r.surfaces.total.mean_rel_error, truth.spp,
                         truth_noise);
      fmt::print("  {:>6} {:>10.1f} {:>9.2f} {:>11.3e} {:>11.3e} {:>11.3e} {:>11.3e}\n", r.spp, r.time_ms, mrays,
                 r.all.total.rel_mse, r.surfaces.total.rel_mse, r.all.total.rmse, r.all.total.mean_rel_error);
      if (!reached && r.all.total.rel_mse <= target) reached = &r;
      if (!reached_surfaces && r.surfaces.total.rel_mse <= target) reached_surfaces = &r;
    }
    csv.close();
    if (!csv) throw Error(fmt::format("{}: could not write the CSV", out));
    fs::rename(out + ".tmp", out);
    const auto say = [&](const char* what, const Row* r) {
      if (r) fmt::print("  relMSE <= {} ({}): first at {} spp, {:.2f} s\n", target, what, r->spp, r->time_ms * 1e-3);
      else fmt::print("  relMSE <= {} ({}): not reached by {} spp\n", target, what, last);
    };
    say("all pixels", reached);
    say("geometry only", reached_surfaces);
    fmt::print("bench_reference: wrote {}\n", out);
    return 0;
  });
}
