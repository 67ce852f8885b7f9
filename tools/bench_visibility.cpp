// bench_visibility: the SSDF's cost (issue 5, item 3). Bakes the distance maps of N vertices with
// Embree, then times, at each visibility resolution R_v: the brute-force reference
// (bake::ssdf_from_map, a few vertices only: O(texels^2)) on the R_v mask and on the full R x R
// map, the host SSDF by boundary texels (bake::BoundarySsdf: one thread, and ssdf_from_maps on all
// threads) and the device pass "bake-visibility" (bake::DeviceVisibilityBaker: GPU time and wall
// time with upload and readback), with ms per vertex, the whole scene extrapolated, the host and
// device's agreement, the share of visible texels and the mean boundary length. A benchmark, not a
// test: it asserts nothing.
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <thread>

#include "bake/cpu_bake.h"
#include "bake/device_visibility.h"
#include "bake/visibility.h"
#include "core/error.h"
#include "tool_common.h"

using namespace sgb;

int main(int argc, char** argv) {
  CLI::App app{"sgbounce benchmark: the SSDF, brute force against boundary texels on the host and the device",
               "bench_visibility"};
  std::string scene_path = SGB_DEFAULT_SCENE;
  uint32_t resolution = 128, vertices = 512, brute_vertices = 4, repeats = 3, threads = 0;
  std::vector<uint32_t> visibility_resolutions = {32, 64};
  tools::DeviceFlags device;
  app.add_option("--scene,-s", scene_path, "scene manifest")->capture_default_str();
  app.add_option("--resolution,-r", resolution, "map resolution R (R x R texels)")->check(CLI::Range(1u, 1024u))->capture_default_str();
  app.add_option("--visibility-resolutions", visibility_resolutions, "visibility resolutions R_v (divisors of R)")
      ->delimiter(',')
      ->capture_default_str();
  app.add_option("--vertices,-n", vertices, "vertices to bake, spread evenly over the scene (0: all)")->capture_default_str();
  app.add_option("--brute-vertices", brute_vertices, "vertices for the brute force (the first ones baked; 0: skip it)")
      ->capture_default_str();
  app.add_option("--repeats", repeats, "runs of each fast SSDF; the median is reported")->check(CLI::Range(1u, 100u))->capture_default_str();
  app.add_option("--threads", threads, "host threads of the batched host SSDF (0: all cores)")->capture_default_str();
  tools::add_device_flags(app, device);
  app.set_version_flag("--version", SGB_VERSION);
  return tools::run(app, argc, argv, [&]() -> int {
    for (uint32_t rv : visibility_resolutions) bake::check_visibility_resolution(resolution, rv);
    tools::LoadedScene loaded = tools::load_scene_and_environment(scene_path, 0, 0);
    if (!loaded.scene) throw InputError(fmt::format("{}: the manifest names no glTF scene; the SSDF needs geometry", scene_path));
    const Scene& scene = *loaded.scene;
    const uint32_t total = uint32_t(scene.positions.size());
    const uint32_t count_asked = vertices == 0 ? total : std::min(vertices, total);
    // Evenly spaced ranges of 64 (as bench_bake): a contiguous range would be one mesh only.
    const uint32_t chunk = std::min(64u, count_asked);
    const uint32_t chunks = (count_asked + chunk - 1) / chunk;
    const uint32_t count = chunks * chunk;
    const size_t texels = size_t(resolution) * resolution;
    std::vector<float> maps(size_t(count) * texels);
    const EmbreeScene embree(scene.positions, scene.triangles);
    bake::MapBakeSettings st;
    st.resolution = resolution;
    const auto wall = [](auto&& f) {
      const auto t0 = std::chrono::steady_clock::now();
      f();
      return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    };
    const auto median = [](std::vector<double> v) {
      std::sort(v.begin(), v.end());
      return v[v.size() / 2];
    };
    const double bake_ms = wall([&] {
      for (uint32_t c = 0; c < chunks; ++c)
        bake::bake_maps_embree(scene, embree, st, uint32_t(uint64_t(c) * (total - chunk) / std::max(1u, chunks - 1)), chunk,
                               std::span<float>(maps).subspan(size_t(c) * chunk * texels, chunk * texels));
    });
    vk::Context context(tools::context_options(device));
    const uint32_t hw = std::max(1u, std::thread::hardware_concurrency());
    fmt::print("bench_visibility: scene '{}', {} of {} vertices ({} ranges of {}), {}x{} maps (Embree bake {:.0f} ms), "
               "{} host threads, device {}\n",
               loaded.manifest.name, count, total, chunks, chunk, resolution, resolution, bake_ms, hw,
               context.device_info().name);
    const auto line = [&](const std::string& what, double ms, uint32_t n) {
      fmt::print("  {:<52} {:9.3f} ms/vertex   whole scene ~{:.1f} s\n", what, ms / n, ms / n * 1e-3 * total);
    };
    const uint32_t brute = std::min(brute_vertices, count);
    if (brute > 0) {
      std::vector<float> one;
      const double ms = wall([&] {
        for (uint32_t v = 0; v < brute; ++v) one = bake::ssdf_from_map(std::span<const float>(maps).subspan(v * texels, texels), resolution);
      });
      line(fmt::format("brute force at R = {} ({} vertices)", resolution, brute), ms, brute);
    }
    bake::DeviceVisibilityBaker baker(context);
    for (uint32_t rv : visibility_resolutions) {
      const size_t vtexels = size_t(rv) * rv;
      fmt::print(" R_v = {}:\n", rv);
      if (brute > 0) {
        std::vector<float> one;
        const double ms = wall([&] {
          for (uint32_t v = 0; v < brute; ++v) {
            const std::vector<uint8_t> mask = bake::visibility_mask(std::span<const float>(maps).subspan(v * texels, texels), resolution, rv);
            std::vector<float> as_map(mask.size());
            for (size_t t = 0; t < mask.size(); ++t) as_map[t] = mask[t] ? 0.0f : 1.0f;
            one = bake::ssdf_from_map(as_map, rv);
          }
        });
        line(fmt::format("brute force on the mask ({} vertices)", brute), ms, brute);
      }
      // One thread, row by row: the mask and the boundary SSDF.
      const bake::BoundarySsdf ssdf(rv);
      std::vector<float> host(size_t(count) * vtexels), batch(host.size()), device_out(host.size());
      bake::BoundarySsdf::Stats stats;
      std::vector<double> single, threaded, device_gpu, device_wall;
      for (uint32_t rep = 0; rep < repeats; ++rep) {
        stats = {};
        single.push_back(wall([&] {
          for (uint32_t v = 0; v < count; ++v) {
            const std::vector<uint8_t> mask = bake::visibility_mask(std::span<const float>(maps).subspan(v * texels, texels), resolution, rv);
            const bake::BoundarySsdf::Stats s = ssdf.compute(mask, std::span<float>(host).subspan(v * vtexels, vtexels));
            stats.visible += s.visible;
            stats.boundary += s.boundary;
          }
        }));
        threaded.push_back(wall([&] { bake::ssdf_from_maps(maps, count, resolution, rv, batch, threads); }));
      }
      if (rv <= SGB_BAKE_VISIBILITY_MAX_RESOLUTION) {
        baker.run(maps, count, resolution, rv, device_out);  // warm-up: lavapipe compiles at the first dispatch
        for (uint32_t rep = 0; rep < repeats; ++rep) {
          double gpu_ms = 0.0;
          device_wall.push_back(wall([&] { gpu_ms = baker.run(maps, count, resolution, rv, device_out).gpu_ms; }));
          device_gpu.push_back(gpu_ms);
        }
      }
      line("host, boundary texels, 1 thread", median(single), count);
      line(fmt::format("host, boundary texels, ssdf_from_maps ({} threads)", threads ? threads : hw), median(threaded), count);
      double worst = 0.0;
      for (size_t t = 0; t < host.size(); ++t) worst = std::max(worst, double(std::abs(host[t] - batch[t])));
      if (!device_gpu.empty()) {
        line("device bake-visibility (GPU time)", median(device_gpu), count);
        line("device bake-visibility (wall, with transfers)", median(device_wall), count);
        double device_worst = 0.0;
        uint64_t signs = 0;
        for (size_t t = 0; t < host.size(); ++t) {
          device_worst = std::max(device_worst, double(std::abs(host[t] - device_out[t])));
          signs += std::signbit(host[t]) != std::signbit(device_out[t]);
        }
        fmt::print("  device vs host: max |difference| {:.3g} rad, {} sign differences\n", device_worst, signs);
      } else {
        fmt::print("  device: skipped (R_v above the pass's {})\n", SGB_BAKE_VISIBILITY_MAX_RESOLUTION);
      }
      fmt::print("  visible texels {:.1f}%, mean boundary {:.1f} texels of {} ({:.1f}%), host batch vs row by row {:.3g}\n",
                 100.0 * double(stats.visible) / double(host.size()), double(stats.boundary) / count, vtexels,
                 100.0 * double(stats.boundary) / double(host.size()), worst);
    }
    return 0;
  });
}
