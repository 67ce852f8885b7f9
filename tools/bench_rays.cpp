// bench_rays: rays per second of the compute BVH traversal (lavapipe or a GPU) against Embree on
// the same rays and the same machine, for coherent camera rays (8x8 pixel tiles per work group)
// and incoherent cosine-hemisphere rays leaving the surfaces those camera rays hit. Also checks
// that both tracers agree. A benchmark, not a test: it prints numbers and asserts nothing.
#include <fmt/format.h>

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <thread>

#include "frame/ray_caster.h"
#include "scene/embree_scene.h"
#include "scene/ray_sets.h"
#include "scene/scene.h"
#include "scene/ray_compare.h"
#include "tool_common.h"

using namespace sgb;

int main(int argc, char** argv) {
  CLI::App app{"sgbounce ray benchmark: compute BVH traversal against Embree on the same rays", "bench_rays"};
  std::string mesh = std::string(SGB_SCENES_DIR) + "/paper_scene.glb";
  std::string json_path;
  bool procedural = false;
  uint32_t width = 1024, height = 768, repeats = 5;
  uint32_t embree_threads = 0;
  BvhBuildOptions bvh_options;
  std::string quality = "high";
  tools::DeviceFlags device;
  app.add_option("--mesh", mesh, "glTF scene to trace (default: the paper scene)");
  app.add_flag("--procedural", procedural, "trace the built-in procedural scene instead of --mesh");
  app.add_option("--width", width, "camera rays: image width")->check(CLI::Range(8u, 8192u));
  app.add_option("--height", height, "camera rays: image height")->check(CLI::Range(8u, 8192u));
  app.add_option("--repeats", repeats, "timed repetitions per ray set (median reported)")->check(CLI::Range(1u, 100u));
  app.add_option("--embree-threads", embree_threads, "Embree threads (0: all cores)");
  app.add_option("--json", json_path, "also write the results as JSON");
  app.add_option("--bvh-quality", quality, "BVH build quality: low, medium or high (spatial splits)")
      ->check(CLI::IsMember({"low", "medium", "high"}))
      ->capture_default_str();
  app.add_option("--leaf-size", bvh_options.max_leaf_size, "most triangles per BVH leaf")
      ->check(CLI::Range(1u, SGB_BVH_MAX_LEAF))
      ->capture_default_str();
  app.add_option("--traversal-cost", bvh_options.traversal_cost, "SAH cost of a node step against one triangle test")
      ->check(CLI::Range(0.05f, 20.0f))
      ->capture_default_str();
  tools::add_device_flags(app, device);
  return tools::run(app, argc, argv, [&] {
    std::vector<glm::vec3> positions;
    std::vector<glm::uvec3> triangles;
    // The camera: the file's (or one framing it), the paper scene's for the procedural scene.
    Camera camera;
    if (procedural) {
      raysets::TriangleSoup s = raysets::procedural_scene(256);
      positions = std::move(s.positions);
      triangles = std::move(s.triangles);
    } else {
      Scene scene = load_gltf(mesh);
      camera = resolve_camera(SceneManifest{}, &scene);
      positions = std::move(scene.positions);
      triangles = std::move(scene.triangles);
    }
    bvh_options.quality = quality == "low" ? BvhQuality::Low : quality == "medium" ? BvhQuality::Medium : BvhQuality::High;
    const Bvh bvh = build_bvh(positions, triangles, bvh_options);
    const uint32_t threads = embree_threads ? embree_threads : std::max(1u, std::thread::hardware_concurrency());
    vk::Context context(tools::context_options(device));
    fmt::print("scene: {} ({} triangles)\n", procedural ? "procedural" : mesh, triangles.size());
    fmt::print("device: {}; Embree on {} threads\n", context.device_info().name, threads);
    fmt::print("BVH: {} nodes, {} leaves, {} triangle references, depth {}, SAH cost {:.2f}, built in {:.1f} ms\n",
               bvh.stats.node_count, bvh.stats.leaf_count, bvh.stats.triangle_references, bvh.stats.max_depth,
               bvh.stats.sah_cost, bvh.stats.build_ms);

    EmbreeScene embree(positions, triangles);
    RayCaster caster(context, bvh);
    std::vector<gpu::Ray> camera_rays = raysets::camera_rays(camera, width, height);
    std::vector<gpu::RayHit> camera_hits(camera_rays.size());
    embree.intersect(camera_rays, camera_hits, threads);
    std::vector<gpu::Ray> hemisphere = raysets::hemisphere_rays_from_hits(camera_rays, camera_hits, positions, triangles, 7);

    nlohmann::json results = nlohmann::json::array();
    fmt::print("\n{:<28} {:>9} {:>14} {:>14} {:>8}  {}\n", "ray set", "rays", "compute Mray/s", "Embree Mray/s", "ratio",
               "agreement");
    auto run_set = [&](const std::string& name, const std::vector<gpu::Ray>& rays) {
      std::vector<gpu::RayHit> reference(rays.size());
      caster.trace(rays);  // warm-up: lavapipe compiles the pipeline at its first dispatch
      std::vector<double> gpu_ms, embree_ms;
      RayCaster::Result r;
      for (uint32_t i = 0; i < repeats; ++i) {
        r = caster.trace(rays);
        gpu_ms.push_back(r.gpu_ms);
        embree_ms.push_back(embree.intersect(rays, reference, threads));
      }
      const RayComparison cmp = compare_hits(reference, r.hits);
      const double compute = double(rays.size()) / (tools::median(gpu_ms) * 1e3);
      const double cpu = double(rays.size()) / (tools::median(embree_ms) * 1e3);
      fmt::print("{:<28} {:>9} {:>14.2f} {:>14.2f} {:>8.2f}  {:.4f}% hit/miss, {:.4f}% same triangle\n", name, rays.size(),
                 compute, cpu, compute / cpu, 100.0 * cmp.agreement(), 100.0 * cmp.triangle_agreement());
      results.push_back({{"ray_set", name},
                         {"rays", rays.size()},
                         {"compute_mrays_per_s", compute},
                         {"embree_mrays_per_s", cpu},
                         {"compute_ms_median", tools::median(gpu_ms)},
                         {"embree_ms_median", tools::median(embree_ms)},
                         {"agreement", cmp.agreement()},
                         {"triangle_agreement", cmp.triangle_agreement()}});
    };
    run_set(fmt::format("camera {}x{} (coherent)", width, height), camera_rays);
    run_set("hemisphere (incoherent)", hemisphere);
    if (!json_path.empty()) {
      nlohmann::json doc = {{"device", context.device_info().name},
                            {"embree_threads", threads},
                            {"triangles", triangles.size()},
                            {"bvh_nodes", bvh.stats.node_count},
                            {"bvh_depth", bvh.stats.max_depth},
                            {"bvh_sah_cost", bvh.stats.sah_cost},
                            {"bvh_build_ms", bvh.stats.build_ms},
                            {"results", results}};
      std::ofstream(json_path) << doc.dump(2) << "\n";
    }
    return 0;
  });
}
