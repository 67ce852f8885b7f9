// bench: the renderer's time-vs-error benchmark (issue 8). In one run: the converged truth (the
// reference tracer, mode combined = direct + one-bounce indirect, the manifest's camera, cached);
// the reference's own curve (one progressive render, snapshots at 1, 2, 4, ... spp, each one's
// tracing time and error); and our renderer swept one factor at a time around the defaults (N_s,
// N_D, R, K, interpolation, fallback), each setting timed over --frames frames after warm-up
// frames and its radiance compared with the truth on the surfaces (the truth's coverage) and on
// all pixels. Our frame time is the GPU frame (report.gpu_total_ms): it excludes the bake and the
// one-time passes (pipeline compiles and vertex-visibility run in the warm-up frames). Writes
// bench.csv (every point), bench.svg (log-log plot: the reference curve, our points by factor,
// their Pareto front) and bench.md (the front, the default, the equal-error speedups), each
// atomically, and prints the summary. --quick: a smaller image and sweep (under 10 minutes on the
// project's 2-core machine, even with empty caches).
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <thread>

#include "bench_peer.h"
#include "bench_plot.h"
#include "core/error.h"
#include "direct_setup.h"
#include "image/metrics.h"
#include "reference_common.h"

namespace fs = std::filesystem;
using namespace sgb;
using Clock = std::chrono::steady_clock;

namespace {

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

using bench::CurvePoint;
using bench::PeerCurve;


// The reference's time to our error. Only interpolated inside the curve: below its lowest error
// the answer is a lower bound (its last point, bound ">"), above its 1-spp error an upper one
// (bound "<=": one sample per pixel is the least the tracer renders).
struct EqualError {
  double ref_ms = std::nan("");
  std::string bound;  // "" interpolated, ">" the reference needs more than ref_ms, "<=" at most ref_ms
  double speedup = std::nan("");
};

EqualError equal_error(const std::vector<CurvePoint>& curve, double our_error, double our_ms) {
  EqualError eq;
  if (curve.empty() || !(our_error > 0.0) || !std::isfinite(our_error) || !(our_ms > 0.0)) return eq;
  if (curve.front().rel_mse <= our_error) {
    eq.ref_ms = curve.front().time_ms;
    eq.bound = "<=";
  } else if (const double t = tools::time_for_error(curve, our_error); t < 0.0) {
    eq.ref_ms = curve.back().time_ms;
    eq.bound = ">";
  } else {
    eq.ref_ms = t;
  }
  eq.speedup = eq.ref_ms / our_ms;
  return eq;
}

// "1.3 s (~104 spp)" etc.: the reference's time at equal error, in words, for the tables.
std::string describe_equal_error(const EqualError& eq, const std::vector<CurvePoint>& curve) {
  if (std::isnan(eq.ref_ms)) return "n/a";
  const double ms_per_spp = curve.back().time_ms / curve.back().spp;
  if (eq.bound == ">")
    return fmt::format("> {:.0f} ms (our error is below the curve's range: its best is {:.2e} at {} spp)", eq.ref_ms,
                       curve.back().rel_mse, curve.back().spp);
  if (eq.bound == "<=") return fmt::format("<= {:.1f} ms (1 spp already reaches it)", eq.ref_ms);
  return fmt::format("{:.0f} ms (~{:.0f} spp)", eq.ref_ms, eq.ref_ms / ms_per_spp);
}

std::string describe_speedup(const EqualError& eq) {
  if (std::isnan(eq.speedup)) return "n/a";
  const std::string v = eq.speedup >= 10 ? fmt::format("{:.0f}x", eq.speedup) : fmt::format("{:.1f}x", eq.speedup);
  if (eq.bound == ">") return "> " + v;
  if (eq.bound == "<=") return "<= " + v;
  return v;
}

// One setting of our renderer; the defaults are the renderer's (tools/direct_setup.h).
struct Setting {
  // The factor this point sweeps: N_s, N_D, R, K, interpolation, fallback, aa (antialiasing mode and
  // S), accumulate (frames of a progressive still).
  std::string factor = "default";
  uint32_t samples = 16, terms = 48, resolution = 128, lobes = 32;
  bool exact = false, fallback = true;
  std::string aa = tools::DirectFlags{}.aa;
  uint32_t pixel_samples = tools::DirectFlags{}.pixel_samples;
  uint32_t accumulate = 1;  // frames averaged (render --accumulate)
  std::string denoise = tools::DirectFlags{}.denoise;  // on | off
  uint32_t denoise_iterations = tools::DirectFlags{}.denoise_iterations;
  std::string denoise_weights = tools::DirectFlags{}.denoise_weights;

  std::string aa_text() const { return aa == "off" ? "aa off" : fmt::format("aa {} S {}", aa, pixel_samples); }
  std::string denoise_text() const {
    return denoise == "off" ? "denoise off" : fmt::format("denoise {} x{}", denoise_weights, denoise_iterations);
  }
  std::string describe() const {
    return fmt::format("N_s {}, N_D {}, R {}, K {}, {}, fallback {}, {}, {}{}", samples, terms, resolution, lobes,
                       exact ? "exact" : "fast", fallback ? "on" : "off", aa_text(), denoise_text(),
                       accumulate > 1 ? fmt::format(", {} frames accumulated", accumulate) : "");
  }
  // The swept value, short (the plot's labels).
  std::string value() const {
    if (factor == "N_s") return fmt::format("Ns {}", samples);
    if (factor == "N_D") return fmt::format("ND {}", terms);
    if (factor == "R") return fmt::format("R {}", resolution);
    if (factor == "K") return fmt::format("K {}", lobes);
    if (factor == "interpolation") return exact ? "exact" : "fast";
    if (factor == "fallback") return fallback ? "fb on" : "fb off";
    if (factor == "aa") return aa == "off" ? "aa off" : fmt::format("{} {}", aa == "adaptive" ? "adapt" : "unif", pixel_samples);
    if (factor == "accumulate") return fmt::format("x{}", accumulate);
    if (factor == "denoise")
      return denoise == "off" ? "dn off" : fmt::format("dn {}{}", denoise_weights == "geometry" ? "g" : "", denoise_iterations);
    return "default";
  }
  tools::DirectFlags flags(const tools::DirectFlags& base) const {
    tools::DirectFlags f = base;
    f.mode = "combined";
    f.samples = samples;
    f.bake_terms = terms;
    f.bake_resolution = resolution;
    f.lobes = lobes;
    f.interpolation = exact ? "exact" : "fast";
    f.fallback = fallback ? "on" : "off";
    f.aa = aa;
    f.pixel_samples = pixel_samples;
    f.denoise = denoise;
    f.denoise_iterations = denoise_iterations;
    f.denoise_weights = denoise_weights;
    return f;
  }
};

struct Sweep {
  std::vector<uint32_t> samples, terms, resolutions, lobes;
  std::vector<std::pair<std::string, uint32_t>> aa;  // (mode, S)
  std::vector<uint32_t> accumulate;                   // frames
  std::vector<std::pair<std::string, uint32_t>> denoise;  // (weights, iterations); ("off", 0): off
};

// The default first, then each factor's values other than the default's (the default's point is
// shared by every factor's sweep).
std::vector<Setting> settings_of(const Sweep& sw) {
  const Setting def;
  std::vector<Setting> out{def};
  const auto add = [&](const char* factor, auto&& modify) {
    Setting s = def;
    s.factor = factor;
    modify(s);
    out.push_back(s);
  };
  for (uint32_t v : sw.samples)
    if (v != def.samples) add("N_s", [&](Setting& s) { s.samples = v; });
  for (uint32_t v : sw.terms)
    if (v != def.terms) add("N_D", [&](Setting& s) { s.terms = v; });
  for (uint32_t v : sw.resolutions)
    if (v != def.resolution) add("R", [&](Setting& s) { s.resolution = v; });
  for (uint32_t v : sw.lobes)
    if (v != def.lobes) add("K", [&](Setting& s) { s.lobes = v; });
  add("interpolation", [](Setting& s) { s.exact = true; });
  add("fallback", [](Setting& s) { s.fallback = false; });
  for (const auto& [mode, S] : sw.aa)
    if (mode != def.aa || S != def.pixel_samples)
      add("aa", [&](Setting& s) {
        s.aa = mode;
        s.pixel_samples = S;
      });
  for (uint32_t v : sw.accumulate)
    if (v != def.accumulate) add("accumulate", [&](Setting& s) { s.accumulate = v; });
  for (const auto& [weights, iterations] : sw.denoise) {
    const bool on = weights != "off";
    if (on == (def.denoise == "on") && (!on || (weights == def.denoise_weights && iterations == def.denoise_iterations)))
      continue;
    add("denoise", [&](Setting& s) {
      s.denoise = on ? "on" : "off";
      if (on) {
        s.denoise_weights = weights;
        s.denoise_iterations = iterations;
      }
    });
  }
  return out;
}

struct Result {
  Setting setting;
  double frame_median_ms = 0.0, frame_min_ms = 0.0;
  ImageMetrics surfaces, all;
  bool bake_hit = true;
  double bake_ms = -1.0;  // the bake's own time when it was baked in this run, else < 0
  bool pareto = false;
  EqualError eq;
};

void write_atomic(const fs::path& path, const std::string& content) {
  tools::write_file_atomically(path.string(), content.data(), content.size(), "bench: output");
}

std::string now_utc() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%d %H:%M UTC", &tm);
  return buf;
}

std::string load_average() {
  std::ifstream f("/proc/loadavg");
  double a = 0;
  return f >> a ? fmt::format("{:.2f}", a) : std::string("?");
}

std::string command_line(int argc, char** argv) {
  std::string s = fs::path(argv[0]).filename().string();
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    s += a.find_first_of(" \t'\"") == std::string::npos ? " " + a : " '" + a + "'";
  }
  return s;
}

std::string csv_number(double v, const char* spec = "{:.6e}") {
  return std::isfinite(v) ? fmt::format(fmt::runtime(spec), v) : std::string();
}

const std::map<std::string, std::string>& factor_colors() {
  static const std::map<std::string, std::string> c = {
      {"N_s", "#1f77b4"},           {"N_D", "#ff7f0e"},      {"R", "#2ca02c"},      {"K", "#d62728"},
      {"interpolation", "#9467bd"}, {"fallback", "#8c564b"}, {"aa", "#e377c2"},
      {"accumulate", "#17becf"},    {"denoise", "#ff9896"},  {"default", "#000000"}};
  return c;
}


}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"sgbounce benchmark: our renderer's settings against the reference tracer, time vs error", "bench"};
  std::string scene = SGB_DEFAULT_SCENE;
  std::string out_dir = "out/bench";
  std::string cache_dir;
  tools::DirectFlags base;  // the renderer's defaults; bench sets the swept fields
  uint32_t width = 256, height = 192, truth_spp = 2048, curve_spp = 256, frames = 5, warmup = 2;
  bool quick = false;
  std::string peer_csv;
  CLI::Option* width_opt = app.add_option("--width,-W", width, "image width (--quick: 128)")
                               ->check(CLI::Range(1u, kMaxImageSide))
                               ->capture_default_str();
  CLI::Option* height_opt = app.add_option("--height,-H", height, "image height (--quick: 96)")
                                ->check(CLI::Range(1u, kMaxImageSide))
                                ->capture_default_str();
  app.add_option("--scene,-s", scene, "scene manifest")->capture_default_str();
  app.add_option("--out,-o", out_dir, "output folder (created): bench.csv, bench.svg, bench.md")->capture_default_str();
  CLI::Option* frames_opt = app.add_option("--frames,-n", frames, "timed frames per setting (--quick: 3)")
                                ->check(CLI::Range(1u, 1000u))
                                ->capture_default_str();
  app.add_option("--warmup", warmup, "untimed frames per setting first (pipeline compiles, vertex-visibility)")
      ->check(CLI::Range(1u, 100u))
      ->capture_default_str();
  CLI::Option* truth_opt =
      app.add_option("--truth-spp", truth_spp, "samples of the converged truth (cached; --quick: 1024)")
          ->check(CLI::Range(1u, 1u << 24))
          ->capture_default_str();
  CLI::Option* curve_opt =
      app.add_option("--curve-spp", curve_spp, "last snapshot of the reference's curve (a power of two)")
          ->check(CLI::Range(1u, 1u << 16))
          ->capture_default_str();
  app.add_option("--bake-cache", base.bake_cache, "bake cache folder (the one `bake` and `render` use)")
      ->capture_default_str();
  app.add_option("--env-cache", base.env_cache, "cache folder of environment SG fits")->capture_default_str();
  app.add_option("--cache-dir", cache_dir, "reference cache (default as for `reference`)");
  app.add_option("--peer", peer_csv,
                 "a peer renderer's time-vs-error CSV at the same size (tools/scripts/bench_mitsuba.py): its curves go "
                 "in the plot and the equal-error speedups against them in bench.md");
  app.add_flag("--quick", quick, "128x96, truth 1024 spp, 3 frames, a smaller sweep that keeps every factor");
  tools::DeviceFlags device;
  tools::add_device_flags(app, device);
  app.set_version_flag("--version", SGB_VERSION);

  return tools::run(app, argc, argv, [&]() -> int {
    const Clock::time_point t_start = Clock::now();
    if (quick) {
      // Explicit flags win over --quick's values.
      if (!width_opt->count()) width = 128;
      if (!height_opt->count()) height = 96;
      if (!truth_opt->count()) truth_spp = 1024;
      if (!frames_opt->count()) frames = 3;
      // 256 spp costs < 1 s at 128x96 and keeps the default's error inside the curve's range.
      if (!curve_opt->count()) curve_spp = 256;
    }
    if (curve_spp & (curve_spp - 1)) throw InputError(fmt::format("--curve-spp {}: must be a power of two", curve_spp));
    const uint64_t truth_seed = 0x5eed7247ull, curve_seed = 1;  // bench_reference's: the cached truths are shared
    // The sweep: one factor at a time around the defaults. --quick keeps every factor with fewer values.
    // Its bakes are what empty caches cost: with Embree on this 2-core VM, under load, R 128 / N_D 48
    // took 243 s, R 128 / N_D 16 124 s (the maps are traced again for each N_D), R 64 53 s; R 32 instead
    // of 64 keeps the R factor for a fraction of that (and a wider contrast), so the quick run stays
    // well under 10 minutes even from scratch.
    const std::vector<std::pair<std::string, uint32_t>> aa_sweep = {
        {"off", 1}, {"adaptive", 2}, {"adaptive", 4}, {"adaptive", 8}, {"adaptive", 16}, {"uniform", 4}, {"uniform", 16}};
    const std::vector<std::pair<std::string, uint32_t>> denoise_sweep = {
        {"off", 0}, {"geometry", 1}, {"geometry", 3}, {"luminance", 2}};
    const Sweep sweep =
        quick ? Sweep{{2, 4, 8, 16, 32, 64}, {16, 48}, {32, 128}, {16, 32, 64}, aa_sweep, {4, 16}, denoise_sweep}
              : Sweep{{1, 2, 4, 8, 16, 32, 64, 128}, {8, 16, 32, 48}, {32, 64, 128}, {8, 16, 32, 64, 128}, aa_sweep,
                      {2, 4, 8, 16, 32}, denoise_sweep};
    const std::vector<Setting> settings = settings_of(sweep);

    // Bad input before any work: the output folder, the scene, every setting against the scene.
    const fs::path out(out_dir);
    std::error_code ec;
    if (fs::exists(out, ec) && !fs::is_directory(out, ec))
      throw InputError(fmt::format("--out {}: exists and is not a folder", out_dir));
    tools::LoadedScene loaded = tools::load_scene_and_environment(scene, width, height);
    if (!loaded.scene || loaded.scene->triangles.empty())
      throw InputError(
          fmt::format("{}: bench needs a scene with geometry (the indirect light is gathered on it)", scene));
    const SceneManifest& m = loaded.manifest;
    for (const Setting& s : settings) tools::check_direct(s.flags(base), loaded, scene);
    const std::vector<PeerCurve> peers = peer_csv.empty() ? std::vector<PeerCurve>{}
                                                          : bench::read_peer_curves(peer_csv, width, height);
    fs::create_directories(out, ec);
    if (ec) throw InputError(fmt::format("--out {}: cannot create the folder: {}", out_dir, ec.message()));

    vk::Context context(tools::context_options(device));
    const std::string device_name = context.device_info().name;
    const uint32_t threads = std::thread::hardware_concurrency();
    const std::string date = now_utc(), load_at_start = load_average();
    fmt::print("bench: scene '{}' ({}), {}x{}, mode combined, device {}, {} thread(s){}\n", m.name, m.source, width,
               height, device_name, threads, quick ? ", quick" : "");

    // 1. The truth.
    const auto tracer = tools::make_tracer(loaded);
    const reference::CacheInputs inputs = tools::cache_inputs(loaded);
    const reference::ReferenceCache rcache(cache_dir.empty() ? reference::default_cache_dir() : cache_dir);
    reference::ReferenceSettings st;
    st.width = width;
    st.height = height;
    st.mode = reference::Mode::Combined;
    st.spp = truth_spp;
    st.seed = truth_seed;
    st.on_progress = tools::terminal_progress("truth");
    bool truth_hit = false;
    Clock::time_point t0 = Clock::now();
    const reference::ReferenceImage truth = reference::render_cached(*tracer, inputs, st, &rcache, m.name, &truth_hit);
    const double truth_noise = tools::truth_relmse_noise(truth);  // added to every measurement
    const std::string truth_line = fmt::format(
        "the reference tracer, mode combined, {} spp over each pixel's area (box filter: stratified sub-pixel "
        "positions), seed {:#x}, {} ({:.1f} s of tracing, {:.1f} s here); its own noise adds relMSE ~{:.1e}",
        truth.spp, truth_seed, truth_hit ? "from the cache" : "rendered", truth.time_ms * 1e-3, seconds_since(t0),
        truth_noise);
    fmt::print("bench: truth: {}\n", truth_line);
    std::fflush(stdout);

    // 2. Every bake and environment fit the sweep needs, before anything is timed, so that the
    // reference's curve and our settings are timed back to back under the same load.
    std::vector<std::pair<uint32_t, uint32_t>> bakes;  // (R, N_D), in the order the settings first need them
    for (const Setting& s : settings)
      if (std::find(bakes.begin(), bakes.end(), std::pair{s.resolution, s.terms}) == bakes.end())
        bakes.emplace_back(s.resolution, s.terms);
    struct BakeRecord {
      bool hit = true;
      double bake_ms = -1.0;  // the bake's own time when baked in this run
    };
    std::map<std::pair<uint32_t, uint32_t>, BakeRecord> bake_records;
    std::vector<std::string> bake_log;  // one entry per bake, for bench.md
    const std::string load_at_bakes = load_average();
    for (const auto& [R, terms] : bakes) {
      Setting s;
      s.resolution = R;
      s.terms = terms;
      // As prepare_direct does (which the sweep then calls: a cache hit by then).
      tools::DirectSetup d = tools::check_direct(s.flags(base), loaded, scene);
      d.bake_settings.use_device = context.device_info().type != VK_PHYSICAL_DEVICE_TYPE_CPU;
      const bake::BakeCache cache(base.bake_cache);
      t0 = Clock::now();
      bool hit = false;
      bake::BakeOutputs b;
      {
        tools::BakeProgressLine progress_line;
        b = bake::load_or_bake(cache, *loaded.scene, &context, d.bake_settings, progress_line.callback(), &hit);
      }
      BakeRecord& rec = bake_records[{R, terms}];
      rec.hit = hit;
      std::string what;
      if (hit) {
        what = fmt::format("read from the cache in {:.1f} s", seconds_since(t0));
      } else {
        rec.bake_ms = b.times.total_ms;
        what = fmt::format("baked in {:.1f} s (maps {:.1f} s, PCA {:.1f} s)", rec.bake_ms * 1e-3,
                           b.times.maps_ms * 1e-3, b.times.pca_ms * 1e-3);
      }
      bake_log.push_back(fmt::format("{} / {} {}", R, terms, what));
      fmt::print("bench: bake R {}, N_D {}: {} ({})\n", R, terms, what, cache.path_for(*loaded.scene, d.bake_settings));
      std::fflush(stdout);
    }
    const EnvFitCache fit_cache(base.env_cache);
    std::map<uint32_t, EnvFit> fits;
    for (const Setting& s : settings) {
      if (fits.count(s.lobes)) continue;
      EnvFitSettings fit_settings;
      fit_settings.lobes = s.lobes;
      bool fit_hit = false;
      t0 = Clock::now();
      fits[s.lobes] = fit_cache.load_or_fit(loaded.environment, fit_settings, &fit_hit);
      if (!fit_hit) fmt::print("bench: environment fitted as K {} lobes in {:.1f} s\n", s.lobes, seconds_since(t0));
    }

    // 3. The reference's own curve: one progressive render; snapshot N equals a render of N samples.
    const std::string load_at_curve = load_average();
    std::vector<CurvePoint> curve;
    st.spp = curve_spp;
    st.seed = curve_seed;
    for (uint32_t s = 1; s <= curve_spp; s *= 2) st.snapshots.push_back(s);
    st.on_progress = tools::terminal_progress("curve");
    st.on_snapshot = [&](const reference::ReferenceImage& img) {
      const ImageMetrics surf = compare_images(img.radiance, truth.radiance, &truth.coverage);
      const ImageMetrics all = compare_images(img.radiance, truth.radiance);
      curve.push_back({img.spp, img.time_ms, surf.total.rel_mse, all.total.rel_mse, surf.total.mean_rel_error,
                       all.total.mean_rel_error});
    };
    tracer->render(st);
    for (const CurvePoint& c : curve)
      fmt::print("bench: reference {:>4} spp: {:8.1f} ms, relMSE {:.3e} surfaces, {:.3e} all\n", c.spp, c.time_ms,
                 c.rel_mse, c.rel_mse_all);

    // 4. Our sweep. One renderer (its pipeline cache persists across settings); per bake, its
    // settings back to back.
    const std::string load_at_sweep = load_average();
    FrameRenderer renderer(context);
    renderer.set_environment(loaded.environment);
    renderer.set_scene(*loaded.scene);
    // Sets the renderer up for `s` (the bake when it changes, the lobes when they change), then the
    // warm-up and the timed frames.
    std::optional<std::pair<uint32_t, uint32_t>> current_bake;
    uint32_t current_lobes = 0;
    std::optional<tools::DirectSetup> setup;
    bool first_measurement = true;
    const auto measure = [&](const Setting& s) {
      const tools::DirectFlags flags = s.flags(base);
      if (current_bake != std::pair{s.resolution, s.terms}) {
        setup = tools::check_direct(flags, loaded, scene);
        tools::prepare_direct(*setup, flags, loaded, context, renderer);  // the bake (from the cache now) and the lobes
        current_bake = std::pair{s.resolution, s.terms};
        current_lobes = s.lobes;
      } else if (s.lobes != current_lobes) {
        renderer.set_light_lobes(gpu_light_lobes(fits.at(s.lobes).lobes));
        current_lobes = s.lobes;
      }
      FrameSettings fs = tools::frame_settings(loaded);
      tools::apply_direct(*setup, flags, fs);
      fs.read_radiance = true;  // as `time` does: a frame of the batch renderer renders and reads back

      // Warm-up: lavapipe compiles each pipeline at its first dispatch, and the first frame after
      // new lobes or visibility runs vertex-visibility; neither is part of a frame's cost. The
      // process's first setting gets 3 more: without them its frames came out 6-25% slower than the
      // same setting's at the end of the sweep in 3 of 4 runs (with them: 1-4%, the control below).
      const uint32_t settle = first_measurement ? 3 : 0;
      first_measurement = false;
      for (uint32_t w = 0; w < warmup + settle; ++w) renderer.render(fs);
      std::vector<double> times;
      ImageF last_radiance;
      // An accumulated still is timed whole (all its frames' GPU time), fewer times.
      const uint32_t repeats = s.accumulate > 1 ? std::max(1u, std::min(frames, 8u / std::min(s.accumulate, 8u))) : frames;
      for (uint32_t f = 0; f < repeats; ++f) {
        if (s.accumulate > 1) {
          AccumulatedFrame acc = render_accumulated(renderer, fs, s.accumulate);
          last_radiance = std::move(acc.radiance);
          times.push_back(acc.gpu_ms);
          continue;
        }
        FrameResult last = renderer.render(fs);
        double ms = last.report.gpu_total_ms;
        // Should a one-time pass still run here (it must not), keep it out of the frame's time.
        for (const graph::PassTiming& t : last.report.passes)
          if (t.name == "vertex-visibility") ms -= t.gpu_ms;
        times.push_back(ms);
        last_radiance = std::move(*last.radiance);
      }
      Result r;
      r.setting = s;
      r.frame_median_ms = tools::median(times);
      r.frame_min_ms = *std::min_element(times.begin(), times.end());
      const ImageF image = tools::rgb_of(last_radiance);
      r.surfaces = compare_images(image, truth.radiance, &truth.coverage);
      r.all = compare_images(image, truth.radiance);
      const BakeRecord& rec = bake_records.at({s.resolution, s.terms});
      r.bake_hit = rec.hit;
      r.bake_ms = rec.bake_ms;
      r.eq = equal_error(curve, r.surfaces.total.rel_mse, r.frame_median_ms);
      return r;
    };
    std::vector<Result> results(settings.size());
    size_t done = 0;
    for (const auto& bake_key : bakes)
      for (size_t i = 0; i < settings.size(); ++i) {
        const Setting& s = settings[i];
        if (std::pair{s.resolution, s.terms} != bake_key) continue;
        const Result& r = results[i] = measure(s);
        fmt::print(
            "bench: [{:>2}/{}] {:<13} {:<10} ({}): frame {:7.1f} ms (min {:.1f}), relMSE {:.3e} surfaces, {:.3e} all; "
            "equal-error speedup {}\n",
            ++done, settings.size(), s.factor, s.value(), s.describe(), r.frame_median_ms, r.frame_min_ms,
            r.surfaces.total.rel_mse, r.all.total.rel_mse, describe_speedup(r.eq));
        std::fflush(stdout);
      }
    // A control: the default once more at the end. Its drift from the first measurement is how far
    // the machine's load moved the times during the sweep (the VM is shared; NOTES.md: 10-30%).
    const Result control = measure(settings.front());
    const std::string control_line = fmt::format(
        "the default timed again after the sweep: {:.1f} ms (min {:.1f}) against {:.1f} (min {:.1f}) first; "
        "relMSE {:.4g} against {:.4g}",
        control.frame_median_ms, control.frame_min_ms, results.front().frame_median_ms, results.front().frame_min_ms,
        control.surfaces.total.rel_mse, results.front().surfaces.total.rel_mse);
    fmt::print("bench: control: {}\n", control_line);

    // The Pareto front of our points (median frame time, relMSE on the surfaces).
    std::vector<bench::TimeError> pts;
    for (const Result& r : results) pts.push_back({r.frame_median_ms, r.surfaces.total.rel_mse});
    const std::vector<size_t> front = bench::pareto_front(pts);
    for (size_t i : front) results[i].pareto = true;

    // 5. Outputs.
    const std::string cmd = command_line(argc, argv);
    const std::string our_time = fmt::format(
        "GPU frame time (report.gpu_total_ms, radiance readback included), median and minimum of {} frames after {} "
        "warm-up frames (an accumulated still: all its frames' GPU time, timed fewer times); it excludes the bake and "
        "the one-time passes (pipeline compiles, vertex-visibility)",
        frames, warmup);
    std::string csv;
    csv += fmt::format(
        "# bench: scene {}, {}x{}, mode combined, truth {} spp (seed {:#x}, noise relMSE ~{:.1e}); {}, "
        "{} thread(s); {}\n",
        m.name, width, height, truth.spp, truth_seed, truth_noise, device_name, threads, date);
    csv += "# frame_ms of ours: " + our_time +
           ". Of the reference: its tracing time to that many spp (snapshots of one progressive render)\n";
    csv += "# errors against the truth: *_surfaces on its covered pixels, *_all on every pixel. equal_error_bound: "
           "empty = interpolated (log-log) on the reference curve; '>' = our error is below the curve's range (the "
           "time is its last point: the reference needs more); '<=' = its 1-spp point already reaches our error\n";
    csv += "# command: " + cmd + "\n";
    csv +=
        "kind,factor,samples,bake_terms,bake_resolution,lobes,interpolation,fallback,aa,pixel_samples,accumulate,spp,"
        "frame_ms_median,frame_ms_min,"
        "relmse_surfaces,relmse_all,mean_rel_error_surfaces,mean_rel_error_all,pareto,reference_time_at_equal_error_ms,"
        "equal_error_bound,speedup_at_equal_error,bake_from_cache,bake_ms,denoise\n";
    for (const Result& r : results) {
      const Setting& s = r.setting;
      csv += fmt::format("ours,{},{},{},{},{},{},{},{},{},{},,{:.3f},{:.3f},{:.6e},{:.6e},{:.6e},{:.6e},{},{},{},{},{},{},{}\n",
                         s.factor, s.samples, s.terms, s.resolution, s.lobes, s.exact ? "exact" : "fast",
                         s.fallback ? "on" : "off", s.aa, s.pixel_samples, s.accumulate, r.frame_median_ms, r.frame_min_ms, r.surfaces.total.rel_mse,
                         r.all.total.rel_mse, r.surfaces.total.mean_rel_error, r.all.total.mean_rel_error,
                         r.pareto ? 1 : 0, csv_number(r.eq.ref_ms, "{:.3f}"), r.eq.bound,
                         csv_number(r.eq.speedup, "{:.4g}"), r.bake_hit ? 1 : 0,
                         r.bake_ms >= 0 ? fmt::format("{:.0f}", r.bake_ms) : "",
                         s.denoise == "off" ? "off" : fmt::format("{} {}", s.denoise_weights, s.denoise_iterations));
    }
    for (const CurvePoint& c : curve)
      csv += fmt::format("reference,reference,,,,,,,,,,{},{:.3f},{:.3f},{:.6e},{:.6e},{:.6e},{:.6e},0,,,,,,\n", c.spp,
                         c.time_ms, c.time_ms, c.rel_mse, c.rel_mse_all, c.mean_rel, c.mean_rel_all);
    for (const PeerCurve& pc : peers)
      for (const CurvePoint& c : pc.points)
        csv += fmt::format("peer,{},,,,,,,,,,{},{:.3f},{:.3f},{:.6e},{:.6e},,,0,,,,,,\n", pc.name, c.spp, c.time_ms,
                           c.time_ms, c.rel_mse, c.rel_mse_all);
    write_atomic(out / "bench.csv", csv);

    bench::Plot plot;
    plot.title =
        fmt::format("sgbounce time vs error: scene '{}', {}x{}, combined (direct + one bounce)", m.name, width, height);
    plot.subtitle = {
        fmt::format("{}, {} thread(s), {}", device_name, threads, date),
        "ours: median GPU frame on lavapipe (bake and one-time passes excluded); reference: Embree tracing time, "
        "same CPU"};
    plot.x_label = "time (ms)";
    plot.y_label = fmt::format("relMSE on surfaces (truth: {} spp)", truth.spp);
    bench::Series ref{"reference (labels: spp)", "#7f7f7f", true, true, {}};
    for (const CurvePoint& c : curve)
      ref.points.push_back({c.time_ms, c.rel_mse, fmt::format("{}", c.spp), false, false});
    plot.series.push_back(ref);
    const char* const peer_colors[] = {"#bcbd22", "#6b6b00", "#393b79", "#843c39"};
    for (size_t i = 0; i < peers.size(); ++i) {
      bench::Series ps{peers[i].name + " (peer; labels: spp)", peer_colors[i % 4], true, true, {}};
      for (const CurvePoint& c : peers[i].points)
        ps.points.push_back({c.time_ms, c.rel_mse, fmt::format("{}", c.spp), false, false});
      plot.series.push_back(ps);
    }
    // The default first: its large marker then lies under the small ones of the settings next to it.
    for (const char* factor : {"default", "N_s", "N_D", "R", "K", "interpolation", "fallback", "aa", "accumulate", "denoise"}) {
      const bool is_default = factor == std::string("default");
      // The default's settings go in the legend (three short lines): as a label they would cover the points around it.
      const Setting d;
      bench::Series se{is_default ? fmt::format("default\nN_s {}, N_D {}, R {}, K {},\n{} interpolation, fallback {},\n{}, {}",
                                                d.samples, d.terms, d.resolution, d.lobes, d.exact ? "exact" : "fast",
                                                d.fallback ? "on" : "off", d.aa_text(), d.denoise_text())
                                  : std::string(factor),
                       factor_colors().at(factor),
                       false,
                       false,
                       {}};
      for (const Result& r : results)
        if (r.setting.factor == factor)
          se.points.push_back({r.frame_median_ms, r.surfaces.total.rel_mse, r.setting.value(), r.pareto, is_default});
      if (!se.points.empty()) plot.series.push_back(se);
    }
    for (size_t i : front) plot.front.push_back(pts[i]);
    plot.front_name = "Pareto front (ours)";
    write_atomic(out / "bench.svg", bench::svg_plot(plot));

    const Result& def = results.front();
    std::string md;
    md +=
        fmt::format("# bench: time vs error, scene '{}' ({}x{}{})\n\n", m.name, width, height, quick ? ", quick" : "");
    md += fmt::format(
        "`{}` on {}, {} thread(s), {}; {:.0f} s in all. The machine is shared: load average {} at the start, "
        "{} before the bakes, {} before the reference's curve, {} before our sweep, {} at the end.\n\n",
        cmd, device_name, threads, date, seconds_since(t_start), load_at_start, load_at_bakes, load_at_curve,
        load_at_sweep, load_average());
    md += fmt::format("- Truth: {}.\n", truth_line);
    md += fmt::format(
        "- Reference curve: one progressive render (seed {}), {} spp in {:.1f} ms (relMSE {:.3g}) to {} spp in "
        "{:.0f} ms (relMSE {:.3g}), surfaces.\n",
        curve_seed, curve.front().spp, curve.front().time_ms, curve.front().rel_mse, curve.back().spp,
        curve.back().time_ms, curve.back().rel_mse);
    md += fmt::format(
        "- Ours: mode combined; {}. Errors on the truth's covered pixels (surfaces); each factor is swept "
        "around the default, whose point every factor shares.\n",
        our_time);
    md +=
        "- Equal-error speedup: the reference's time to reach our relMSE (log-log interpolation on its curve) / our "
        "median frame time; where our error is below the curve's range the reference's last point gives a lower bound "
        "(>), never an extrapolation.\n\n";
    md += fmt::format("## Default setting ({})\n\n", def.setting.describe());
    md += fmt::format(
        "Frame {:.1f} ms (min {:.1f}); relMSE {:.4g} on surfaces ({:.4g} on all pixels), mean relative error "
        "{:.3f}. The reference reaches that error in {}: speedup **{}**.\n\n",
        def.frame_median_ms, def.frame_min_ms, def.surfaces.total.rel_mse, def.all.total.rel_mse,
        def.surfaces.total.mean_rel_error, describe_equal_error(def.eq, curve), describe_speedup(def.eq));
    md += fmt::format("Control: {}.\n\n", control_line);
    md += fmt::format("## Pareto front ({} of {} settings: no other is both faster and more accurate)\n\n",
                      front.size(), results.size());
    md += "| setting | swept | frame ms (median / min) | relMSE surfaces | relMSE all | reference at equal error | "
          "speedup |\n|---|---|---|---|---|---|---|\n";
    for (size_t i : front) {
      const Result& r = results[i];
      md += fmt::format("| {} | {} | {:.1f} / {:.1f} | {:.4g} | {:.4g} | {} | {} |\n", r.setting.describe(),
                        r.setting.value(), r.frame_median_ms, r.frame_min_ms, r.surfaces.total.rel_mse,
                        r.all.total.rel_mse, describe_equal_error(r.eq, curve), describe_speedup(r.eq));
    }
    for (const PeerCurve& pc : peers) {
      md += fmt::format(
          "\n## Against {} (peer, from {})\n\nIts median render time to reach our relMSE on surfaces (log-log "
          "interpolation on its curve, {} to {} spp) / our median frame time.\n\n| setting | frame ms | relMSE surfaces | "
          "{} at equal error | speedup |\n|---|---|---|---|---|\n",
          pc.name, peer_csv, pc.points.front().spp, pc.points.back().spp, pc.name);
      std::vector<size_t> rows = {0};
      for (size_t i : front)
        if (i != 0) rows.push_back(i);
      for (size_t i : rows) {
        const Result& r = results[i];
        const EqualError eq = equal_error(pc.points, r.surfaces.total.rel_mse, r.frame_median_ms);
        md += fmt::format("| {}{} | {:.1f} | {:.4g} | {} | {} |\n", i == 0 ? "default: " : "", r.setting.describe(),
                          r.frame_median_ms, r.surfaces.total.rel_mse, describe_equal_error(eq, pc.points),
                          describe_speedup(eq));
      }
    }
    md += "\nBakes (R / N_D):";
    for (size_t i = 0; i < bake_log.size(); ++i) md += (i ? "; " : " ") + bake_log[i];
    md += ". Every point: bench.csv; the plot: bench.svg.\n";
    write_atomic(out / "bench.md", md);

    fmt::print("\n{}\nbench: wrote {}, {}, {} in {:.0f} s\n", md, (out / "bench.csv").string(),
               (out / "bench.svg").string(), (out / "bench.md").string(), seconds_since(t_start));
    if (context.validation_message_count())
      throw Error(fmt::format("{} Vulkan validation message(s) (printed above)", context.validation_message_count()));
    return 0;
  });
}
