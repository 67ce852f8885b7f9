// bench_bake: the bake's stages on the device against the Embree CPU bake of the same maps, in the
// same run (issue 5's benchmark). By default the distance-map stage on a sample of vertices: rays
// per second of the compute bake ("bake-maps" on the device), of Embree with 8-ray packets and with
// single rays, their agreement, and the time the whole scene would take at that rate. With --whole,
// the whole bake both ways (run_bake: maps, PCA, coefficients, visibility, statistics), each in a
// child process of its own so that each bake's peak host memory is its own.
#include <fmt/format.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <thread>

#include "bake/bake_service.h"
#include "bake/cpu_bake.h"
#include "bake/device_bake.h"
#include "bake/device_pca.h"
#include "bake/pca.h"
#include "core/error.h"
#include "scene/bvh.h"
#include "shared/hemisphere.h"
#include "tool_common.h"

using namespace sgb;

namespace {

// The manifest's scene, which a bake needs.
tools::LoadedScene load_bake_scene(const std::string& scene_path) {
  tools::LoadedScene loaded = tools::load_scene_and_environment(scene_path, 0, 0);
  if (!loaded.scene) throw InputError(fmt::format("{}: the manifest names no glTF scene; a bake needs geometry", scene_path));
  return loaded;
}

// One whole bake's numbers, sent from the child process that ran it.
struct WholeBake {
  int ok = 0;
  int input_error = 0;  // the child's failure was an InputError (bad manifest, scene or settings)
  char error[1024] = {};
  bake::BakeTimes times;
  uint64_t device_peak_bytes = 0;
  uint64_t rays = 0;
  uint32_t pca_iterations = 0;
  uint32_t terms = 0;                  // N_D and R_v as the bake resolved them
  uint32_t visibility_resolution = 0;
  double explained_variance = 0.0;
  double host_peak_mib = 0.0;  // the child's peak resident set (wait4)
};

// Runs the whole bake of the manifest (no cache) in a child process: the compute bake on `device`,
// or the Embree bake. Throws when the child fails, with its message.
WholeBake run_whole_bake(const std::string& scene_path, const tools::DeviceFlags& device, bool compute,
                         uint32_t resolution) {
  int fds[2];
  if (pipe(fds) != 0) throw Error("bench_bake --whole: pipe() failed");
  std::fflush(stdout);
  const pid_t pid = fork();
  if (pid < 0) {
    close(fds[0]);
    close(fds[1]);
    throw Error("bench_bake --whole: fork() failed");
  }
  if (pid == 0) {
    close(fds[0]);
    WholeBake r;
    try {
      const tools::LoadedScene loaded = load_bake_scene(scene_path);
      std::unique_ptr<vk::Context> context;
      if (compute) context = std::make_unique<vk::Context>(tools::context_options(device));
      bake::BakeSettings settings;
      settings.maps.resolution = resolution;
      settings.use_device = compute;
      const bake::BakeOutputs out = bake::run_bake(*loaded.scene, context.get(), settings, nullptr, nullptr);
      r.times = out.times;
      r.device_peak_bytes = out.device_peak_bytes;
      r.rays = out.rays;
      r.pca_iterations = out.pca_iterations;
      r.terms = out.terms;
      r.visibility_resolution = out.visibility.resolution;
      r.explained_variance = out.explained_variance;
      r.ok = 1;
    } catch (const InputError& e) {
      r.input_error = 1;
      std::snprintf(r.error, sizeof(r.error), "%s", e.what());
    } catch (const std::exception& e) {
      std::snprintf(r.error, sizeof(r.error), "%s", e.what());
    }
    const ssize_t n = write(fds[1], &r, sizeof(r));
    _exit(n == ssize_t(sizeof(r)) && r.ok ? 0 : 1);
  }
  close(fds[1]);
  WholeBake r;
  size_t got = 0;
  while (got < sizeof(r)) {
    const ssize_t n = read(fds[0], reinterpret_cast<char*>(&r) + got, sizeof(r) - got);
    if (n <= 0) break;
    got += size_t(n);
  }
  close(fds[0]);
  int status = 0;
  rusage usage{};
  wait4(pid, &status, 0, &usage);
  if (got != sizeof(r)) throw Error(fmt::format("bench_bake --whole: the {} bake's process ended without a result (status {})",
                                                compute ? "compute" : "Embree", status));
  if (!r.ok && r.input_error) throw InputError(r.error);
  if (!r.ok) throw Error(fmt::format("bench_bake --whole: the {} bake failed: {}", compute ? "compute" : "Embree", r.error));
  r.host_peak_mib = double(usage.ru_maxrss) / 1024.0;
  return r;
}

// --whole: `pairs` pairs of whole bakes, the compute bake first in even pairs, Embree first in odd
// ones. Per bake: its stages, peak memory; per pair: the compute bake's time over the Embree
// bake's, as measured and with both PCA stages set to the pair's mean (the PCA is the same host code
// on the same-sized data in both bakes; its time varies between runs by more than the maps differ).
int run_whole(const std::string& scene_path, const tools::DeviceFlags& device, uint32_t resolution, uint32_t pairs) {
  std::vector<double> raw, evened;
  for (uint32_t p = 0; p < pairs; ++p) {
    WholeBake c, e;
    for (int k = 0; k < 2; ++k) {
      const bool compute = (k == 0) == (p % 2 == 0);
      WholeBake& r = compute ? c : e;
      r = run_whole_bake(scene_path, device, compute, resolution);
      if (p == 0 && k == 0) {  // the settings as the first bake resolved them
        fmt::print("bench_bake --whole: scene {}, {}x{} maps, N_D {}, {}x{} visibility (the bake's defaults), {} pair(s), no cache\n",
                   scene_path, resolution, resolution, r.terms, r.visibility_resolution, r.visibility_resolution, pairs);
        fmt::print("  {:<5} {:<8} {:>9} {:>9} {:>7} {:>7} {:>7} {:>9} {:>7} {:>10} {:>10}\n", "pair", "bake", "maps s", "PCA s",
                   "coef s", "vis s", "stats s", "total s", "Mray/s", "host MiB", "device MiB");
      }
      const bake::BakeTimes& t = r.times;
      fmt::print("  {:<5} {:<8} {:9.1f} {:9.1f} {:7.1f} {:7.1f} {:7.1f} {:9.1f} {:7.2f} {:10.0f} {:10.0f}\n", p + 1,
                 compute ? "compute" : "Embree", t.maps_ms * 1e-3, t.pca_ms * 1e-3, t.coefficients_ms * 1e-3,
                 t.visibility_ms * 1e-3, t.statistics_ms * 1e-3, t.total_ms * 1e-3, double(r.rays) / (t.maps_ms * 1e3),
                 r.host_peak_mib, double(r.device_peak_bytes) / (1 << 20));
    }
    const double mean_pca = 0.5 * (c.times.pca_ms + e.times.pca_ms);
    raw.push_back(c.times.total_ms / e.times.total_ms);
    evened.push_back((c.times.total_ms - c.times.pca_ms + mean_pca) / (e.times.total_ms - e.times.pca_ms + mean_pca));
    fmt::print("  pair {}: compute / Embree {:.3f}x, {:.3f}x with the PCA evened ({} first; PCA {} and {} iterations, explained variance {:.6f} and {:.6f})\n",
               p + 1, raw.back(), evened.back(), p % 2 == 0 ? "compute" : "Embree", c.pca_iterations, e.pca_iterations,
               c.explained_variance, e.explained_variance);
  }
  if (pairs > 1) {
    const auto mean = [](const std::vector<double>& v) {
      double s = 0.0;
      for (double x : v) s += x;
      return s / double(v.size());
    };
    fmt::print("  mean of {} pairs: {:.3f}x, {:.3f}x with the PCA evened\n", pairs, mean(raw), mean(evened));
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"sgbounce benchmark: the bake's compute stages against the Embree CPU bake", "bench_bake"};
  std::string scene_path = SGB_DEFAULT_SCENE;
  uint32_t resolution = 128, vertices = 1024, repeats = 3, pca_rows = 1024, pca_block = 64;
  std::string dump_maps;
  tools::DeviceFlags device;
  app.add_option("--scene,-s", scene_path, "scene manifest")->capture_default_str();
  app.add_option("--resolution,-r", resolution, "map resolution R (R x R texels)")->check(CLI::Range(1u, 1024u))->capture_default_str();
  app.add_option("--vertices,-n", vertices, "vertices to bake, spread evenly over the scene (0: all)")->capture_default_str();
  app.add_option("--repeats", repeats, "runs of each bake; the median is reported")->check(CLI::Range(1u, 100u))->capture_default_str();
  app.add_option("--pca-rows", pca_rows, "rows of the PCA data-pass batch (0: skip that part)")->capture_default_str();
  app.add_option("--pca-block", pca_block, "block vectors of the PCA data pass (N_D + oversampling)")->capture_default_str();
  BvhBuildOptions bvh_options = bake::bake_bvh_options();
  app.add_option("--leaf-size", bvh_options.max_leaf_size, "most triangles (or pairs) per BVH leaf of the device bake")
      ->check(CLI::Range(1u, SGB_BVH_MAX_LEAF))
      ->capture_default_str();
  app.add_option("--traversal-cost", bvh_options.traversal_cost,
                 "SAH cost of a node step against one triangle test, for the device bake's BVH")
      ->check(CLI::Range(0.05f, 20.0f))
      ->capture_default_str();
  app.add_flag("--triangle-pairs,!--no-triangle-pairs", bvh_options.triangle_pairs,
               "the device bake's BVH leaves hold pairs of triangles that share an edge")
      ->capture_default_str();
  bool no_embree = false;
  app.add_flag("--no-embree", no_embree, "skip the Embree bakes and the agreement check (the device's work alone, for profilers)");
  bool whole = false;
  app.add_flag("--whole", whole,
               "the whole bake (maps, PCA, coefficients, visibility) both ways, without a cache, each in a child process: "
               "per-stage times, peak host and device memory, the time ratio; --repeats pairs (default 1), alternating which "
               "bake goes first (minutes per pair on lavapipe)");
  app.add_option("--dump-maps", dump_maps,
                 "write the device's maps (raw float32, the measured vertices' rows in order) to this file, to compare "
                 "builds bit for bit");
  tools::add_device_flags(app, device);
  app.set_version_flag("--version", SGB_VERSION);
  return tools::run(app, argc, argv, [&]() -> int {
    if (whole) return run_whole(scene_path, device, resolution, app.count("--repeats") ? repeats : 1);
    const tools::LoadedScene loaded = load_bake_scene(scene_path);
    const Scene& scene = *loaded.scene;
    const uint32_t total = uint32_t(scene.positions.size());
    const uint32_t count = vertices == 0 ? total : std::min(vertices, total);
    // A contiguous range from the middle of the vertex list would be one mesh only; the bake
    // works in contiguous ranges, so measure `count` vertices as evenly spaced ranges of 64.
    const uint32_t chunk = std::min(64u, count);
    const uint32_t chunks = (count + chunk - 1) / chunk;
    std::vector<uint32_t> firsts;
    for (uint32_t c = 0; c < chunks; ++c) firsts.push_back(uint32_t(uint64_t(c) * (total - chunk) / std::max(1u, chunks - 1)));
    const size_t texels = size_t(resolution) * resolution;
    const uint64_t rays = uint64_t(chunks) * chunk * texels;

    vk::Context context(tools::context_options(device));
    const Bvh bvh = build_bvh(scene.positions, scene.triangles, bvh_options);
    const EmbreeScene embree(scene.positions, scene.triangles);
    bake::DeviceMapBaker baker(context, scene, bvh);
    bake::MapBakeSettings st;
    st.resolution = resolution;
    std::vector<float> gpu_maps(chunks * chunk * texels), cpu_maps(gpu_maps.size());

    const auto median = [](std::vector<double> v) {
      std::sort(v.begin(), v.end());
      return v[v.size() / 2];
    };
    const auto wall = [](auto&& f) {
      const auto t0 = std::chrono::steady_clock::now();
      f();
      return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    };
    // Warm-up: lavapipe compiles the pipeline at its first dispatch.
    baker.bake(st, firsts[0], chunk, std::span<float>(gpu_maps).subspan(0, chunk * texels));
    std::vector<double> device_gpu, device_wall, packets, singles;
    uint64_t retraced = 0;
    double retrace_ms = 0.0;
    for (uint32_t rep = 0; rep < repeats; ++rep) {
      double gpu_ms = 0.0;
      device_wall.push_back(wall([&] {
        for (uint32_t c = 0; c < chunks; ++c) {
          const auto res = baker.bake(st, firsts[c], chunk, std::span<float>(gpu_maps).subspan(c * chunk * texels, chunk * texels));
          gpu_ms += res.gpu_ms;
          if (rep == 0) {
            retraced += res.retraced_rays;
            retrace_ms += res.retrace_gpu_ms;
          }
        }
      }));
      device_gpu.push_back(gpu_ms);
      for (bool p : {true, false}) {
        if (no_embree) break;  // the Embree bakes are the comparison; skipped, nothing else changes
        st.embree_packets = p;
        (p ? packets : singles).push_back(wall([&] {
          for (uint32_t c = 0; c < chunks; ++c)
            bake::bake_maps_embree(scene, embree, st, firsts[c], chunk,
                                   std::span<float>(cpu_maps).subspan(c * chunk * texels, chunk * texels));
        }));
      }
    }
    if (!dump_maps.empty()) tools::write_file_atomically(dump_maps, gpu_maps.data(), gpu_maps.size() * sizeof(float), "--dump-maps");
    uint32_t disagree = 0, within = 0, hits = 0;
    const float scale = bake::default_distance_scale(scene);
    for (size_t x = 0; x < (no_embree ? 0 : gpu_maps.size()); ++x) {
      if ((gpu_maps[x] == 0.0f) != (cpu_maps[x] == 0.0f)) ++disagree;
      else if (cpu_maps[x] > 0.0f) {
        ++hits;
        const double a = gpu::sgb_decode_distance(gpu_maps[x], scale, 0.0f), b = gpu::sgb_decode_distance(cpu_maps[x], scale, 0.0f);
        within += std::abs(a - b) <= 0.01 * b;
      }
    }
    fmt::print("bench_bake: scene '{}', {} of {} vertices ({} ranges of {}), {}x{} maps, {} rays, {} on {}\n",
               loaded.manifest.name, chunks * chunk, total, chunks, chunk, resolution, resolution, rays,
               std::thread::hardware_concurrency() == 1 ? "1 thread" : fmt::format("{} threads", std::thread::hardware_concurrency()),
               context.device_info().name);
    fmt::print("  device bake's BVH: {} nodes, {} leaves of at most {} {}, {} triangle references{}, depth {}, SAH cost {:.2f}\n",
               bvh.stats.node_count, bvh.stats.leaf_count, bvh_options.max_leaf_size,
               bvh.triangle_pairs ? "pairs" : "triangles", bvh.stats.triangle_references,
               bvh.triangle_pairs ? fmt::format(" in {} pair references", bvh.stats.pair_references) : std::string(),
               bvh.stats.max_depth, bvh.stats.sah_cost);
    const auto line = [&](const char* what, double ms) {
      fmt::print("  {:<34} {:9.1f} ms  {:7.2f} Mrays/s   whole scene ~{:.0f} s\n", what, ms, double(rays) / (ms * 1e3),
                 ms * 1e-3 * double(total) / double(chunks * chunk));
    };
    line("bake-maps (device, GPU time)", median(device_gpu));
    line("bake-maps (device, wall)", median(device_wall));
    if (!no_embree) {
      line("Embree rtcIntersect8 (CPU)", median(packets));
      line("Embree rtcIntersect1 (CPU)", median(singles));
      fmt::print("  device / best Embree: {:.2f}x the time\n", median(device_wall) / std::min(median(packets), median(singles)));
    }
    fmt::print("  rays retraced after a register-stack overflow (bake-maps-retrace): {} ({:.3f}%) in {:.1f} ms (first repeat)\n",
               retraced, 100.0 * double(retraced) / double(rays), retrace_ms);
    if (!no_embree)
      fmt::print("  agreement: {} hit/miss disagreements, {:.4f}% of hits within 1%\n", disagree,
                 hits ? 100.0 * within / hits : 100.0);
    rusage usage{};
    getrusage(RUSAGE_SELF, &usage);
    const vk::MemoryStats mem = baker.memory();
    fmt::print("  peak memory: host {:.1f} MiB (resident, the whole process), device {:.1f} MiB used, {:.1f} MiB reserved\n",
               double(usage.ru_maxrss) / 1024.0, double(mem.peak_used_bytes) / (1 << 20),
               double(mem.peak_reserved_bytes) / (1 << 20));
    if (pca_rows > 0) {
      // The PCA's data pass (pca.h step 3a) for one batch of rows of the maps' size: on the device
      // (pca-project + pca-accumulate) against the host PCA's first iteration over the same rows.
      const uint32_t cols = uint32_t(texels);
      std::vector<float> x(size_t(pca_rows) * cols), mean(cols, 0.0f), q(size_t(pca_block) * cols);
      for (size_t i = 0; i < x.size(); ++i) x[i] = gpu_maps[i % gpu_maps.size()];
      for (size_t i = 0; i < x.size(); ++i) mean[i % cols] += x[i] / float(pca_rows);
      for (size_t i = 0; i < q.size(); ++i) q[i] = float(bake::pca_start_value(1, 0, uint32_t(i / cols), uint32_t(i % cols)));
      bake::DevicePcaProduct product(context);
      product.run(x, mean, q, pca_rows, cols, pca_block);  // warm-up (pipeline compiles)
      std::vector<double> project, accumulate;
      for (uint32_t rep = 0; rep < repeats; ++rep) {
        const auto r = product.run(x, mean, q, pca_rows, cols, pca_block);
        project.push_back(r.project_ms);
        accumulate.push_back(r.accumulate_ms);
      }
      const bake::MatrixRowSource source(pca_rows, cols, x);
      bake::PcaOptions options;
      options.components = std::min(pca_block, cols) > 8 ? std::min(pca_block, cols) - 8 : 1;
      options.oversampling = std::min(pca_block, cols) - options.components;
      options.max_iterations = 1;
      const bake::PcaResult host = bake::pca_power_iteration(source, options);
      const double flops = 4.0 * pca_rows * double(cols) * pca_block;
      const double device_ms = median(project) + median(accumulate);
      fmt::print("  PCA data pass, {} rows x {} columns, block {}: device {:.1f} ms (project {:.1f} + accumulate {:.1f}, "
                 "{:.1f} GFLOP/s), host {:.1f} ms ({:.1f} GFLOP/s)\n",
                 pca_rows, cols, pca_block, device_ms, median(project), median(accumulate), flops / (device_ms * 1e6),
                 host.history[0].pass_ms, flops / (host.history[0].pass_ms * 1e6));
    }
    return 0;
  });
}
