// bake: the precompute of a scene (issue 5) ahead of time, into the bake cache (the renderer reads it from issue 6 on).
//
//   bake --scene <manifest.json> [--resolution R] [--terms N_D | --max-error E] [--cache DIR]
//        [--vertices A:B] [--device auto|gpu|cpu|embree|<name>] [--out FILE] [--f16]
//
// Answers from the cache when it holds the bake (the summary says "from the cache"), else bakes
// (maps, PCA, coefficients: bake/bake_service.h), stores the bake in the cache and, with --out,
// writes a copy there too. Progress with an ETA on stderr when it is a terminal; per-stage times
// and a summary on stdout. Exit codes (tools::run): 0 done, 2 bad flags or input (nothing is
// written), 1 any other failure.
//
// --vertices A:B bakes the shard [A, B) with its own PCA; merging shards is not implemented yet.
#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "bake/bake_service.h"
#include "core/error.h"
#include "tool_common.h"

using namespace sgb;
namespace fs = std::filesystem;

namespace {

std::string format_bytes(uint64_t b) {
  if (b < 10 * 1024) return fmt::format("{} B", b);
  if (b < 10 * 1024 * 1024) return fmt::format("{:.1f} KiB", double(b) / 1024.0);
  return fmt::format("{:.2f} MiB", double(b) / (1024.0 * 1024.0));
}

std::string format_duration(double s) {
  if (s < 60.0) return fmt::format("{:.0f}s", s);
  if (s < 3600.0) return fmt::format("{}m{:02}s", int(s / 60), int(s) % 60);
  return fmt::format("{}h{:02}m", int(s / 3600), (int(s) / 60) % 60);
}

// "A:B" into [A, B); InputError naming the flag otherwise.
void parse_vertex_range(const std::string& text, uint32_t& begin, uint32_t& end) {
  const size_t colon = text.find(':');
  const auto number = [&](std::string_view s, uint32_t& v) {
    const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
    return !s.empty() && r.ec == std::errc() && r.ptr == s.data() + s.size();
  };
  if (colon == std::string::npos || !number(std::string_view(text).substr(0, colon), begin) ||
      !number(std::string_view(text).substr(colon + 1), end) || begin >= end)
    throw InputError(fmt::format("--vertices '{}': expected A:B with whole numbers A < B (the vertices [A, B))", text));
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"sgbounce bake: per-vertex distance maps, their PCA and coefficients, into the bake cache", "bake"};
  std::string scene_path, cache_dir = bake::default_bake_cache_dir(), vertices, out_path;
  uint32_t resolution = 128, terms = 48;
  double max_error = 0.0;
  bool f16 = false;
  tools::DeviceFlags device;
  app.add_option("--scene,-s", scene_path, "scene manifest (JSON)")->required();
  app.add_option("--resolution,-r", resolution, "map resolution R (R x R texels per vertex)")
      ->check(CLI::Range(1u, 1024u))->capture_default_str();
  auto* terms_opt = app.add_option("--terms,-k", terms, "N_D, the PCA terms kept (with --max-error: the most)")
                        ->check(CLI::Range(1u, 4096u))->capture_default_str();
  auto* error_opt = app.add_option("--max-error,-e", max_error,
                                   "choose N_D as the smallest (up to 48, or R^2 if fewer) whose residual variance ratio is <= E")
                        ->check(CLI::Range(0.0, 1.0));
  error_opt->excludes(terms_opt);
  app.add_option("--cache", cache_dir, "cache folder")->capture_default_str();
  app.add_option("--vertices", vertices, "bake only the vertices [A, B) (a shard), as A:B");
  app.add_option("--device", device.device,
                 "auto (a GPU if present, else lavapipe), gpu, cpu, a substring of the Vulkan device name, "
                 "or embree (the CPU bake, no Vulkan)")
      ->capture_default_str();
  app.add_flag("--validation", device.validation, "enable the Vulkan validation layer");
  app.add_option("--out,-o", out_path, "also write the bake file here");
  app.add_flag("--f16", f16, "store mean, eigenvectors and coefficients as float16");
  app.set_version_flag("--version", SGB_VERSION);

  return tools::run(app, argc, argv, [&]() -> int {
    bake::BakeSettings settings;
    settings.maps.resolution = resolution;
    // With --max-error, N_D goes up to 48 or the texels of a map, whichever is fewer.
    settings.terms = max_error > 0.0 ? std::min(terms, resolution * resolution) : terms;
    settings.max_residual = max_error;
    settings.store_f16 = f16;
    settings.use_device = device.device != "embree";
    if (!vertices.empty()) parse_vertex_range(vertices, settings.vertex_begin, settings.vertex_end);
    if (!out_path.empty() && fs::is_directory(out_path))
      throw InputError(fmt::format("--out {}: is a folder; give a file name", out_path));

    tools::LoadedScene loaded = tools::load_scene_and_environment(scene_path, 0, 0);
    if (!loaded.scene) throw InputError(fmt::format("{}: the manifest names no glTF scene; a bake needs geometry", scene_path));
    const Scene& scene = *loaded.scene;
    const bake::BakeSettings resolved = bake::resolve_settings(scene, settings);  // bad settings: exit 2 before any work

    const bake::BakeCache cache(cache_dir);
    const std::string cache_path = cache.path_for(scene, settings);
    std::optional<bake::BakeOutputs> result = cache.load(scene, settings);
    const bool hit = result.has_value();
    std::string maps_from = "the cache";
    if (!hit) {
      std::unique_ptr<vk::Context> context;
      if (settings.use_device) {
        context = std::make_unique<vk::Context>(tools::context_options(device));
        maps_from = fmt::format("the compute bake on {}", context->device_info().name);
      } else {
        maps_from = "the Embree CPU bake";
      }
      const bool terminal = ::isatty(STDERR_FILENO) == 1;
      const auto progress = [&](const bake::BakeProgress& p) {
        if (!terminal) return;
        std::string line;
        if (p.stage == bake::BakeStage::Maps) {
          const double eta_s = p.done ? p.stage_ms * 1e-3 * double(p.total - p.done) / double(p.done) : 0.0;
          line = fmt::format("maps {}/{} vertices ({:.0f}%), ETA {}", p.done, p.total,
                             p.total ? 100.0 * double(p.done) / double(p.total) : 100.0,
                             p.done ? format_duration(eta_s) : "?");
        } else if (p.stage == bake::BakeStage::Pca) {
          line = fmt::format("pca pass {} (at most {}), {}", p.done, p.total, format_duration(p.stage_ms * 1e-3));
        } else {
          line = "coefficients";
        }
        std::fprintf(stderr, "\r\033[Kbake: %s", line.c_str());
        std::fflush(stderr);
      };
      result = bake::run_bake(scene, context.get(), settings, progress);
      if (terminal) std::fprintf(stderr, "\r\033[K");
      cache.store(scene, settings, *result);
    }
    if (!out_path.empty()) bake::write_bake(out_path, *result, settings.store_f16);

    const bake::BakeOutputs& r = *result;
    fmt::print("bake: scene '{}', vertices {}:{} of {}, {}x{} maps ({} texels){}\n", loaded.manifest.name,
               resolved.vertex_begin, resolved.vertex_end, scene.positions.size(), resolution, resolution, r.texels,
               hit ? ", from the cache" : "");
    if (!hit) {
      fmt::print("  maps from {}\n", maps_from);
      fmt::print("  {:<14} {:10.1f} ms  ({} rays, {:.2f} Mrays/s; maps buffer {})\n", "maps", r.times.maps_ms, r.rays,
                 r.times.maps_ms > 0 ? double(r.rays) / (r.times.maps_ms * 1e3) : 0.0, format_bytes(r.maps_peak_bytes));
      fmt::print("  {:<14} {:10.1f} ms  ({} iterations, {})\n", "pca", r.times.pca_ms, r.pca_iterations,
                 r.pca_converged ? "converged" : "NOT converged: stopped at the iteration limit");
      fmt::print("  {:<14} {:10.1f} ms\n", "coefficients", r.times.coefficients_ms);
      fmt::print("  {:<14} {:10.1f} ms\n", "total", r.times.total_ms);
    }
    fmt::print("  vertices {}, texels {}, N_D {}, explained variance {:.6f}, residual ratio {:.6f}\n", r.vertices,
               r.texels, r.terms, r.explained_variance, r.residual_ratio);
    for (const bake::BakeSection& s : bake::bake_sections(r, settings.store_f16))
      fmt::print("  section {:<15} {:>6} x {:<6} {}  {}\n", s.name, s.rows, s.columns, to_string(s.type),
                 format_bytes(s.bytes.size()));
    std::error_code ec;
    fmt::print("  {} {} ({})\n", hit ? "cache file" : "wrote", cache_path, format_bytes(fs::file_size(cache_path, ec)));
    if (!out_path.empty()) fmt::print("  wrote {} ({})\n", out_path, format_bytes(fs::file_size(out_path, ec)));
    return 0;
  });
}
