// bake: the precompute of a scene (issue 5) ahead of time, into the bake cache (the renderer reads it from issue 6 on).
//
//   bake --scene <manifest.json> [--resolution R] [--terms N_D | --max-error E] [--cache DIR]
//        [--vertices A:B] [--visibility-resolution R_v] [--visibility-terms N_V] [--checkpoint N]
//        [--device auto|gpu|cpu|embree|<name>] [--pca auto|host|device] [--ssdf auto|host|device]
//        [--out FILE] [--f16]
//
// --device auto bakes with compute shaders on a GPU and with Embree when the only Vulkan device is a
// CPU (lavapipe), where Embree is about 3.5x faster; --device cpu forces the compute bake on lavapipe.
//
// Answers from the cache when it holds the bake (the summary says "from the cache"), else bakes
// (maps and visibility, PCA, coefficients: bake/bake_service.h), stores the bake in the cache and,
// with --out, writes a copy there too. Progress with an ETA on stderr when it is a terminal;
// per-stage times and a summary on stdout. Exit codes (tools::run): 0 done, 2 bad flags or input
// (nothing is written), 1 any other failure.
//
// --vertices A:B traces only the shard [A, B) (maps and visibility, no PCA) into the cache. A later
// `bake` without --vertices reads the shards it finds there instead of tracing those vertices and
// runs the PCA over everything: that is the merge. --checkpoint N stores the traced vertices as
// checkpoint shards of N vertices, so a killed bake resumes; they are removed once the bake is stored.
#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <filesystem>
#include <memory>

#include "bake/bake_service.h"
#include "core/error.h"
#include "bake_progress.h"
#include "tool_common.h"

using namespace sgb;
namespace fs = std::filesystem;

namespace {

std::string format_bytes(uint64_t b) {
  if (b < 10 * 1024) return fmt::format("{} B", b);
  if (b < 10 * 1024 * 1024) return fmt::format("{:.1f} KiB", double(b) / 1024.0);
  return fmt::format("{:.2f} MiB", double(b) / (1024.0 * 1024.0));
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
  uint32_t resolution = 128, terms = 48, visibility_resolution = 0, visibility_terms = 0, checkpoint = 0;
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
  app.add_option("--vertices", vertices,
                 "trace only the vertices [A, B) as A:B: a shard, which a later bake without --vertices merges");
  app.add_option("--visibility-resolution", visibility_resolution,
                 "R_v, the SSDF visibility maps' resolution, dividing R (default min(32, R))")
      ->check(CLI::Range(1u, 1024u));
  app.add_option("--visibility-terms", visibility_terms, "N_V, the visibility PCA's terms (default min(32, R_v^2))")
      ->check(CLI::Range(1u, 1u << 20));
  app.add_option("--checkpoint", checkpoint,
                 "store traced maps every N vertices as checkpoint shards, so that a killed bake resumes")
      ->check(CLI::Range(1u, 1u << 30));
  app.add_option("--device", device.device,
                 "auto (a GPU if present, else lavapipe), gpu, cpu, a substring of the Vulkan device name, "
                 "or embree (the CPU bake, no Vulkan)")
      ->capture_default_str();
  app.add_flag("--validation", device.validation, "enable the Vulkan validation layer");
  std::string pca = "auto";
  app.add_option("--pca", pca,
                 "where the PCA runs: auto (the device on a GPU, the host on a CPU device or with embree), host, device")
      ->check(CLI::IsMember({"auto", "host", "device"}))
      ->capture_default_str();
  std::string ssdf = "auto";
  app.add_option("--ssdf", ssdf,
                 "where the visibility's SSDF is computed: auto (in the compute bake's graph on a GPU, the host on a CPU "
                 "device or with embree), host, device")
      ->check(CLI::IsMember({"auto", "host", "device"}))
      ->capture_default_str();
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
    settings.visibility_resolution = visibility_resolution;
    settings.visibility_terms = visibility_terms;
    settings.checkpoint_vertices = checkpoint;
    settings.pca = pca == "host" ? bake::Placement::Host : pca == "device" ? bake::Placement::Device : bake::Placement::Auto;
    settings.ssdf = ssdf == "host" ? bake::Placement::Host : ssdf == "device" ? bake::Placement::Device : bake::Placement::Auto;
    if (settings.ssdf == bake::Placement::Device && device.device == "embree")
      throw InputError("--ssdf device needs a Vulkan device; --device embree has none (use --device cpu or gpu)");
    if (settings.pca == bake::Placement::Device && device.device == "embree")
      throw InputError("--pca device needs a Vulkan device; --device embree has none (use --device cpu or gpu)");
    settings.use_device = device.device != "embree";
    if (!vertices.empty()) parse_vertex_range(vertices, settings.vertex_begin, settings.vertex_end);
    if (!out_path.empty() && fs::is_directory(out_path))
      throw InputError(fmt::format("--out {}: is a folder; give a file name", out_path));

    tools::LoadedScene loaded = tools::load_scene_and_environment(scene_path, 0, 0);
    if (!loaded.scene) throw InputError(fmt::format("{}: the manifest names no glTF scene; a bake needs geometry", scene_path));
    const Scene& scene = *loaded.scene;
    const bake::BakeSettings resolved = bake::resolve_settings(scene, settings);  // bad settings: exit 2 before any work

    const bake::BakeCache cache(cache_dir);
    const bool shard = resolved.vertex_begin != 0 || resolved.vertex_end != scene.positions.size();
    if (shard && !out_path.empty())
      throw InputError("--out with --vertices: a shard goes to the cache only (the merge reads it there)");
    std::unique_ptr<vk::Context> context;
    std::string maps_from = "the Embree CPU bake";
    const auto make_context = [&] {
      if (settings.use_device && !context) {
        context = std::make_unique<vk::Context>(tools::context_options(device));
        // auto on a machine whose only Vulkan device is a CPU (lavapipe): Embree traces the same
        // rays 6-7x faster there (NOTES.md, issue 5); --device cpu still asks for the compute bake.
        if (device.device == "auto" && context->device_info().type == VK_PHYSICAL_DEVICE_TYPE_CPU) {
          settings.use_device = false;
          maps_from = fmt::format("the Embree CPU bake (--device auto found only {}, a CPU; --device cpu "
                                  "runs the compute bake there)",
                                  context->device_info().name);
        } else {
          maps_from = fmt::format("the compute bake on {}", context->device_info().name);
        }
      }
    };
    tools::BakeProgressLine progress_line;
    const bake::BakeProgressFn progress = progress_line.callback();
    std::error_code ec;

    if (shard) {
      const std::string shard_path = cache.shard_path_for(scene, settings);
      std::optional<bake::MapShard> result = cache.load_shard(scene, settings);
      const bool hit = result.has_value();
      if (!hit) {
        make_context();
        result = bake::run_shard(scene, context.get(), settings, progress);
        progress_line.clear();
        cache.store_shard(scene, settings, *result);
      }
      const bake::MapShard& r = *result;
      fmt::print("bake: scene '{}', shard {}:{} of {} vertices, {}x{} maps ({} texels), {}x{} visibility{}\n",
                 loaded.manifest.name, resolved.vertex_begin, resolved.vertex_end, scene.positions.size(), resolution,
                 resolution, r.texels, resolved.visibility_resolution, resolved.visibility_resolution,
                 hit ? ", from the cache" : "");
      if (!hit) {
        fmt::print("  maps from {}\n", maps_from);
        fmt::print("  {:<14} {:10.1f} ms  ({} rays, {:.2f} Mrays/s; SSDF {:.1f} ms of it)\n", "maps", r.maps_ms, r.rays,
                   r.maps_ms > 0 ? double(r.rays) / (r.maps_ms * 1e3) : 0.0, r.ssdf_ms);
      }
      fmt::print("  {} {} ({}); `bake` without --vertices merges the shards it finds\n", hit ? "cache file" : "wrote",
                 shard_path, format_bytes(fs::file_size(shard_path, ec)));
      return 0;
    }

    const std::string cache_path = cache.path_for(scene, settings);
    std::optional<bake::BakeOutputs> result = cache.load(scene, settings);
    const bool hit = result.has_value();
    if (!hit) {
      make_context();
      result = bake::run_bake(scene, context.get(), settings, progress, &cache);
      progress_line.clear();
      cache.store(scene, settings, *result);
      cache.remove_checkpoints(scene, settings);
    }
    if (!out_path.empty()) bake::write_bake(out_path, *result, settings.store_f16);

    const bake::BakeOutputs& r = *result;
    fmt::print("bake: scene '{}', {} vertices, {}x{} maps ({} texels), {}x{} visibility{}\n", loaded.manifest.name,
               scene.positions.size(), resolution, resolution, r.texels, r.visibility.resolution, r.visibility.resolution,
               hit ? ", from the cache" : "");
    if (!hit) {
      fmt::print("  maps from {}{}\n", r.rays ? maps_from : "no tracing",
                 r.shards_used ? fmt::format("; {} vertices read from {} shard{}", r.shard_vertices, r.shards_used,
                                             r.shards_used == 1 ? "" : "s")
                               : "");
      fmt::print("  {:<14} {:10.1f} ms  ({} rays, {:.2f} Mrays/s; SSDF {:.1f} ms of it, on the {}; maps buffer {})\n",
                 "maps", r.times.maps_ms, r.rays, r.times.maps_ms > 0 ? double(r.rays) / (r.times.maps_ms * 1e3) : 0.0,
                 r.times.ssdf_ms, r.device_ssdf ? "device" : "host", format_bytes(r.maps_peak_bytes));
      fmt::print("  {:<14} {:10.1f} ms  ({} iterations, {}, on the {})\n", "pca", r.times.pca_ms, r.pca_iterations,
                 r.pca_converged ? "converged" : "NOT converged: stopped at the iteration limit",
                 r.device_pca ? "device" : "host");
      fmt::print("  {:<14} {:10.1f} ms\n", "coefficients", r.times.coefficients_ms);
      fmt::print("  {:<14} {:10.1f} ms\n", "visibility", r.times.visibility_ms);
      fmt::print("  {:<14} {:10.1f} ms\n", "statistics", r.times.statistics_ms);
      fmt::print("  {:<14} {:10.1f} ms\n", "total", r.times.total_ms);
      if (r.device_peak_bytes) fmt::print("  device memory: peak {} reserved by one stage\n", format_bytes(r.device_peak_bytes));
    }
    fmt::print("  vertices {}, texels {}, N_D {}, explained variance {:.6f}, residual ratio {:.6f}\n", r.vertices,
               r.texels, r.terms, r.explained_variance, r.residual_ratio);
    const bake::BakeStatistics& st = r.statistics;
    fmt::print("  reconstruction ({} sampled vertices): relative distance error mean {:.4f}, median {:.4f}, "
               "p99 {:.4f}, {:.2f}% within 10%; hit/miss flips {:.4f}%\n",
               st.sampled_vertices, st.mean_relative_error, st.median_relative_error, st.p99_relative_error,
               100.0 * st.within_10_percent, 100.0 * st.class_flips);
    fmt::print("  visibility: texels {}, N_V {}, explained variance {:.6f}, visible/occluded flips {:.4f}%; "
               "hit/miss of the distance maps from its sign: {:.4f}% flips\n",
               r.visibility.texels, r.visibility.terms, r.visibility.explained_variance,
               100.0 * st.visibility_sign_flips, 100.0 * st.class_flips_by_visibility);
    for (const bake::BakeSection& s : bake::bake_sections(r, settings.store_f16))
      fmt::print("  section {:<25} {:>6} x {:<6} {}  {}\n", s.name, s.rows, s.columns, to_string(s.type),
                 format_bytes(s.bytes.size()));
    fmt::print("  {} {} ({})\n", hit ? "cache file" : "wrote", cache_path, format_bytes(fs::file_size(cache_path, ec)));
    if (!out_path.empty()) fmt::print("  wrote {} ({})\n", out_path, format_bytes(fs::file_size(out_path, ec)));
    return 0;
  });
}
