// bench_pca: how well PCA compresses the distance maps (issue 5's reconstruction-error check).
// Bakes every vertex's map with Embree (bake/cpu_bake.h) at each resolution, runs the block power
// iteration (bake/pca.h) for the largest N_D asked for, and for each N_D reconstructs every map and
// measures, over the texels that hit something: the mean and 99th-percentile relative distance
// error of the decoded distance (relative to max(d, 1% of the scale), so that contact texels do
// not divide by zero), and the share of texels whose hit/miss class flips (a miss is a value at or
// below sgb_miss_threshold: a distance beyond the scene's diagonal). Prints a table with storage sizes next to
// the paper's (3.0 MB eigenvectors + 7.4 MB coefficients at 128x128, N_D = 48).
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>

#include "bake/cpu_bake.h"
#include "bake/pca.h"
#include "core/error.h"
#include "shared/hemisphere.h"
#include "tool_common.h"

using namespace sgb;

namespace {

std::vector<uint32_t> parse_list(const std::string& text) {
  std::vector<uint32_t> out;
  std::stringstream ss(text);
  for (std::string item; std::getline(ss, item, ',');) out.push_back(uint32_t(std::stoul(item)));
  if (out.empty()) throw InputError("expected a comma-separated list of numbers, e.g. 8,16,32");
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"sgbounce benchmark: PCA reconstruction error of the distance maps", "bench_pca"};
  std::string scene_path = SGB_DEFAULT_SCENE;
  std::string resolutions_text = "32,64", terms_text = "8,16,32,48,64";
  uint32_t stride = 1, oversampling = bake::PcaOptions{}.oversampling;
  app.add_option("--scene,-s", scene_path, "scene manifest")->capture_default_str();
  app.add_option("--resolutions", resolutions_text, "map resolutions R")->capture_default_str();
  app.add_option("--terms", terms_text, "N_D values")->capture_default_str();
  app.add_option("--stride", stride, "bake every n-th vertex (1: all)")->check(CLI::Range(1u, 1000u))->capture_default_str();
  app.add_option("--oversampling", oversampling, "extra block vectors of the power iteration")->capture_default_str();
  app.set_version_flag("--version", SGB_VERSION);
  return tools::run(app, argc, argv, [&]() -> int {
    const std::vector<uint32_t> resolutions = parse_list(resolutions_text);
    std::vector<uint32_t> terms = parse_list(terms_text);
    std::sort(terms.begin(), terms.end());
    tools::LoadedScene loaded = tools::load_scene_and_environment(scene_path, 0, 0);
    if (!loaded.scene) throw InputError(fmt::format("{}: the manifest names no glTF scene", scene_path));
    const Scene& scene = *loaded.scene;
    const EmbreeScene embree(scene.positions, scene.triangles);
    const uint32_t rows = uint32_t((scene.positions.size() + stride - 1) / stride);
    const float scale = bake::default_distance_scale(scene);
    const float miss_below = gpu::sgb_miss_threshold(scale, glm::length(scene.bounds_max - scene.bounds_min));
    fmt::print("bench_pca: scene '{}', {} of {} vertices, distance scale {:.3f}, miss below {:.4f}\n",
               loaded.manifest.name, rows, scene.positions.size(), scale, miss_below);
    fmt::print("  {:>4} {:>4} {:>10} {:>10} {:>10} {:>10} {:>9} {:>11} {:>11}\n", "R", "N_D", "residual", "mean_rel",
               "p99_rel", "class_flip", "iters", "eigvec_MB", "coeff_MB");
    for (uint32_t r : resolutions) {
      const size_t texels = size_t(r) * r;
      std::vector<float> maps(size_t(rows) * texels);
      bake::MapBakeSettings st;
      st.resolution = r;
      st.distance_scale = scale;
      const auto t0 = std::chrono::steady_clock::now();
      for (uint32_t k = 0; k < rows; ++k)
        bake::bake_maps_embree(scene, embree, st, k * stride, 1, std::span<float>(maps).subspan(size_t(k) * texels, texels));
      const double bake_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const bake::MatrixRowSource source(rows, uint32_t(texels), maps, "distance maps");
      bake::PcaOptions options;
      options.components = std::min<uint32_t>(terms.back(), uint32_t(texels));
      options.oversampling = oversampling;
      const bake::PcaResult pca = bake::pca_power_iteration(source, options);
      fmt::print("  (R = {}: Embree bake {:.1f} s, PCA {:.1f} s, {} iterations, {})\n", r, bake_s, pca.total_ms * 1e-3,
                 pca.iterations, pca.converged ? "converged" : "not converged");
      const std::vector<double> coefficients = bake::project_rows(pca, source);
      for (uint32_t nd : terms) {
        if (nd > pca.components) continue;
        std::vector<double> rel;
        uint64_t flips = 0, hits = 0;
        std::vector<double> rec(texels);
        for (uint32_t k = 0; k < rows; ++k) {
          // Reconstruct with the first nd coefficients.
          bake::reconstruct_row(pca, std::span<const double>(coefficients).subspan(size_t(k) * pca.components, nd), rec);
          for (size_t x = 0; x < texels; ++x) {
            const float truth = maps[size_t(k) * texels + x];
            const float y = float(rec[x]);
            const bool truth_hit = truth > 0.0f;
            const bool rec_hit = y > miss_below;
            if (truth_hit != rec_hit) ++flips;
            if (!truth_hit) continue;
            ++hits;
            if (!rec_hit) continue;
            const double d = gpu::sgb_decode_distance(truth, scale, 0.0f);
            const double e = gpu::sgb_decode_distance(y, scale, miss_below);
            rel.push_back(std::abs(e - d) / std::max(d, 0.01 * scale));
          }
        }
        std::sort(rel.begin(), rel.end());
        double mean = 0.0;
        for (double v : rel) mean += v;
        mean /= double(std::max<size_t>(rel.size(), 1));
        const double p99 = rel.empty() ? 0.0 : rel[size_t(0.99 * double(rel.size() - 1))];
        // Storage at float32 for the whole scene (eigenvectors + mean, coefficients).
        const double eig_mb = double(nd + 1) * texels * 4.0 / 1e6;
        const double coeff_mb = double(scene.positions.size()) * nd * 4.0 / 1e6;
        fmt::print("  {:>4} {:>4} {:>10.3e} {:>10.4f} {:>10.4f} {:>10.4f} {:>9} {:>11.2f} {:>11.2f}\n", r, nd,
                   bake::residual_variance_ratio(pca, nd), mean, p99, double(flips) / double(size_t(rows) * texels),
                   pca.iterations, eig_mb, coeff_mb);
      }
    }
    return 0;
  });
}
