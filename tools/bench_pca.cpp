// bench_pca: how well PCA compresses the distance maps (issue 5's reconstruction-error check).
// Bakes every vertex's map with Embree (bake/cpu_bake.h) at each resolution, runs the block power
// iteration (bake/pca.h) for the largest N_D asked for, and for each N_D reconstructs every map and
// measures, over the texels that hit something: the mean and 99th-percentile relative distance
// error of the decoded distance (relative to max(d, 1% of the scale), so that contact texels do
// not divide by zero), and the share of texels whose hit/miss class flips (a miss is a value at or
// below sgb_miss_threshold: a distance beyond the scene's diagonal). Prints a table with storage sizes next to
// the paper's (3.0 MB eigenvectors + 7.4 MB coefficients at 128x128, N_D = 48).
//
// --pca host|device|both picks the PCA (bake/pca.h on the host, bake/device_pca.h on the device); for
// each run it prints the per-iteration data-pass and small-step times, the total and the data pass's
// GFLOP/s (4 rows columns block per pass), and with `both` the agreement (largest principal angle of
// the top-N_D subspaces, largest relative eigenvalue difference). --synthetic ROWSxCOLS skips the
// scene: low-rank data with a decaying spectrum plus noise, so that sizes such as 4096x16384 or
// 39000x1024 can be timed without the paper scene's maps.
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <optional>
#include <sstream>

#include "bake/cpu_bake.h"
#include "bake/device_pca.h"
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

// The PCA(s) --pca asks for, timed; `reference` is the host's when both ran, else the one that ran.
struct PcaRuns {
  std::optional<bake::PcaResult> host, device;
  const bake::PcaResult& reference() const { return host ? *host : *device; }
};

void print_run(const char* label, const bake::PcaResult& pca) {
  const double flops = 4.0 * double(pca.rows) * pca.columns * pca.block;
  double pass_ms = 0.0, small_ms = 0.0;
  fmt::print("  {} PCA, {} rows x {} columns, k {}, block {}: mean pass {:.1f} ms\n", label, pca.rows, pca.columns,
             pca.components, pca.block, pca.mean_ms);
  fmt::print("    {:>4} {:>11} {:>9} {:>10} {:>12} {:>10}\n", "it", "pass_ms", "GFLOP/s", "small_ms", "eig_change", "angle");
  for (const bake::PcaIteration& h : pca.history) {
    pass_ms += h.pass_ms;
    small_ms += h.small_ms;
    fmt::print("    {:>4} {:>11.1f} {:>9.2f} {:>10.1f} {:>12.3g} {:>10.3g}\n", h.iteration, h.pass_ms,
               flops / (h.pass_ms * 1e6), h.small_ms, h.eigenvalue_change.value_or(0.0), h.angle_rad.value_or(0.0));
  }
  const double iterations = double(std::max<size_t>(pca.history.size(), 1));
  fmt::print("    {} iterations ({}), total {:.1f} ms: data pass {:.1f} ms per iteration ({:.2f} GFLOP/s), small steps "
             "{:.1f} ms per iteration\n",
             pca.iterations, pca.converged ? "converged" : "not converged", pca.total_ms, pass_ms / iterations,
             flops * iterations / (pass_ms * 1e6), small_ms / iterations);
}

PcaRuns run_pcas(const std::string& which, vk::Context* context, const bake::RowSource& source,
                 const bake::PcaOptions& options) {
  PcaRuns runs;
  if (which != "device") {
    runs.host = bake::pca_power_iteration(source, options);
    print_run("host", *runs.host);
  }
  if (which != "host") {
    runs.device = bake::device_pca_power_iteration(*context, source, options);
    print_run(fmt::format("device ({})", context->device_info().name).c_str(), *runs.device);
  }
  if (runs.host && runs.device) {
    const uint32_t k = options.components, m = source.columns();
    double worst = 0.0;
    for (uint32_t i = 0; i < k; ++i)
      worst = std::max(worst, std::abs(runs.device->eigenvalues[i] - runs.host->eigenvalues[i]) /
                                  std::max(runs.host->eigenvalues[i], 1e-300));
    fmt::print("  agreement: top-{} subspace angle {:.3e} rad, largest relative eigenvalue difference {:.3e}; "
               "device / host time {:.2f}\n",
               k, bake::subspace_angle(runs.device->eigenvectors, k, runs.host->eigenvectors, k, m), worst,
               runs.device->total_ms / runs.host->total_ms);
  }
  return runs;
}

// ROWSxCOLS.
std::pair<uint64_t, uint32_t> parse_size(const std::string& text) {
  const size_t x = text.find('x');
  try {
    if (x != std::string::npos) {
      const uint64_t rows = std::stoull(text.substr(0, x));
      const uint64_t cols = std::stoull(text.substr(x + 1));
      if (rows > 0 && cols > 0 && cols <= (1u << 24)) return {rows, uint32_t(cols)};
    }
  } catch (const std::exception&) {
  }
  throw InputError(fmt::format("--synthetic {}: expected ROWSxCOLS, e.g. 4096x16384", text));
}

// Rank-64 data with eigenvalues 0.8^i plus noise, about 1 + 0.1 x, as the distance encoding gives:
// x_r = mean + sum_i 0.8^(i/2) g_ri b_i + 0.01 n_r, with b_i pseudo-random unit-ish vectors.
std::vector<float> synthetic_rows(uint64_t rows, uint32_t cols) {
  constexpr uint32_t kRank = 64;
  std::vector<float> basis(size_t(kRank) * cols);
  for (uint32_t i = 0; i < kRank; ++i)
    for (uint32_t j = 0; j < cols; ++j)
      basis[size_t(i) * cols + j] = float(bake::pca_start_value(7, 1, i, j) * std::pow(0.8, 0.5 * i) /
                                          std::sqrt(cols / 3.0));
  std::vector<float> values(rows * cols);
  std::vector<float> g(kRank);
  for (uint64_t r = 0; r < rows; ++r) {
    float* x = &values[r * cols];
    for (uint32_t i = 0; i < kRank; ++i) g[i] = float(bake::pca_start_value(8, 2, uint32_t(r), i)) * 1.7f;
    for (uint32_t j = 0; j < cols; ++j) x[j] = 1.0f + 0.01f * float(bake::pca_start_value(9, 3, uint32_t(r), j));
    for (uint32_t i = 0; i < kRank; ++i) {
      const float* b = &basis[size_t(i) * cols];
      for (uint32_t j = 0; j < cols; ++j) x[j] += g[i] * b[j];
    }
  }
  return values;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"sgbounce benchmark: PCA reconstruction error of the distance maps", "bench_pca"};
  std::string scene_path = SGB_DEFAULT_SCENE;
  std::string resolutions_text = "32,64", terms_text = "8,16,32,48,64";
  uint32_t stride = 1, oversampling = bake::PcaOptions{}.oversampling;
  std::string encoding = "scaled-inverse";
  std::string clusters = "none";
  float scale_factor = 0.1f;
  std::string pca_kind = "host", synthetic;
  uint32_t max_iterations = bake::PcaOptions{}.max_iterations;
  tools::DeviceFlags device;
  app.add_option("--scene,-s", scene_path, "scene manifest")->capture_default_str();
  app.add_option("--resolutions", resolutions_text, "map resolutions R")->capture_default_str();
  app.add_option("--terms", terms_text, "N_D values")->capture_default_str();
  app.add_option("--stride", stride, "bake every n-th vertex (1: all)")->check(CLI::Range(1u, 1000u))->capture_default_str();
  app.add_option("--encoding", encoding,
                 "what PCA compresses: scaled-inverse (s / (s + d), miss 0: the bake's), linear (min(d, D) / D, "
                 "miss 1) or inverse (s / d clamped to 1, miss 0); D is the scene's diagonal")
      ->check(CLI::IsMember({"scaled-inverse", "linear", "inverse"}))
      ->capture_default_str();
  app.add_option("--clusters", clusters, "none (one PCA) or mesh (one PCA per glTF mesh primitive)")
      ->check(CLI::IsMember({"none", "mesh"}))
      ->capture_default_str();
  app.add_option("--scale", scale_factor, "s as a fraction of the scene's diagonal")->capture_default_str();
  app.add_option("--oversampling", oversampling, "extra block vectors of the power iteration")->capture_default_str();
  app.add_option("--pca", pca_kind, "which PCA: host (bake/pca.h), device (compute shaders) or both (and their agreement)")
      ->check(CLI::IsMember({"host", "device", "both"}))
      ->capture_default_str();
  app.add_option("--synthetic", synthetic,
                 "ROWSxCOLS: time the PCA on synthetic data instead of the scene's maps (N_D = the largest --terms)");
  app.add_option("--max-iterations", max_iterations, "data passes at most")->check(CLI::Range(1u, 1000u))->capture_default_str();
  tools::add_device_flags(app, device);
  app.set_version_flag("--version", SGB_VERSION);
  return tools::run(app, argc, argv, [&]() -> int {
    const std::vector<uint32_t> resolutions = parse_list(resolutions_text);
    std::vector<uint32_t> terms = parse_list(terms_text);
    std::sort(terms.begin(), terms.end());
    std::unique_ptr<vk::Context> context;
    if (pca_kind != "host") context = std::make_unique<vk::Context>(tools::context_options(device));
    if (!synthetic.empty()) {
      const auto [rows, cols] = parse_size(synthetic);
      fmt::print("bench_pca: synthetic {} rows x {} columns ({:.1f} MiB), N_D {}, oversampling {}\n", rows, cols,
                 double(rows) * cols * 4.0 / (1 << 20), terms.back(), oversampling);
      const std::vector<float> values = synthetic_rows(rows, cols);
      const bake::MatrixRowSource source(rows, cols, values, "synthetic rows");
      bake::PcaOptions options;
      options.components = std::min(terms.back(), cols);
      options.oversampling = oversampling;
      options.max_iterations = max_iterations;
      run_pcas(pca_kind, context.get(), source, options);
      return 0;
    }
    tools::LoadedScene loaded = tools::load_scene_and_environment(scene_path, 0, 0);
    if (!loaded.scene) throw InputError(fmt::format("{}: the manifest names no glTF scene", scene_path));
    const Scene& scene = *loaded.scene;
    const EmbreeScene embree(scene.positions, scene.triangles);
    const uint32_t rows = uint32_t((scene.positions.size() + stride - 1) / stride);
    const float diagonal = glm::length(scene.bounds_max - scene.bounds_min);
    const float scale = scale_factor * diagonal;
    const float miss_below = gpu::sgb_miss_threshold(scale, diagonal);
    // The alternative encodings, from and to a distance (negative: miss). Each has a value that
    // means "beyond the scene": its miss class.
    const auto encode = [&](double d) -> float {
      if (encoding == "linear") return d < 0.0 ? 1.0f : float(std::min(d, double(diagonal)) / diagonal);
      if (encoding == "inverse") return d < 0.0 ? 0.0f : float(std::min(1.0, scale / std::max(d, 1e-9)));
      return d < 0.0 ? 0.0f : gpu::sgb_encode_distance(float(d), scale);
    };
    const auto decode = [&](float y) -> double {
      if (encoding == "linear") return y >= 0.999f ? -1.0 : std::max(0.0f, y) * double(diagonal);
      if (encoding == "inverse") return y <= scale / diagonal ? -1.0 : scale / std::min(y, 1.0f);
      return gpu::sgb_decode_distance(y, scale, miss_below);
    };
    fmt::print("bench_pca: scene '{}', {} of {} vertices, encoding {}, distance scale {:.3f} ({} of the diagonal)\n",
               loaded.manifest.name, rows, scene.positions.size(), encoding, scale, scale_factor);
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
      // The bake's values as distances (the truth), re-encoded for PCA.
      std::vector<double> truth(maps.size());
      for (size_t x = 0; x < maps.size(); ++x) {
        truth[x] = maps[x] > 0.0f ? gpu::sgb_decode_distance(maps[x], scale, 0.0f) : -1.0;
        maps[x] = encode(truth[x]);
      }
      // Clusters: contiguous row ranges (rows follow the vertex order, and meshes are vertex ranges).
      std::vector<std::pair<uint32_t, uint32_t>> groups;
      if (clusters == "mesh") {
        for (const MeshRange& m : scene.meshes) {
          const uint32_t b = (m.first_vertex + stride - 1) / stride;
          const uint32_t e = std::min(rows, (m.first_vertex + m.vertex_count + stride - 1) / stride);
          if (e > b) groups.push_back({b, e});
        }
      } else {
        groups.push_back({0, rows});
      }
      std::vector<bake::PcaResult> pcas;
      std::vector<std::vector<double>> coefficients;
      double pca_ms = 0.0;
      uint32_t iterations = 0;
      bool converged = true;
      for (const auto& [b, e] : groups) {
        const bake::MatrixRowSource source(e - b, uint32_t(texels),
                                           std::span<const float>(maps).subspan(size_t(b) * texels, size_t(e - b) * texels),
                                           "distance maps");
        bake::PcaOptions options;
        options.components = std::min<uint32_t>(terms.back(), uint32_t(texels));
        options.oversampling = oversampling;
        options.max_iterations = max_iterations;
        const PcaRuns runs = run_pcas(pca_kind, context.get(), source, options);
        pcas.push_back(runs.reference());
        coefficients.push_back(runs.host ? bake::project_rows(pcas.back(), source)
                                         : bake::device_project_rows(*context, pcas.back(), source));
        pca_ms += pcas.back().total_ms;
        iterations = std::max(iterations, pcas.back().iterations);
        converged = converged && pcas.back().converged;
      }
      fmt::print("  (R = {}: Embree bake {:.1f} s, PCA {:.1f} s over {} cluster(s), at most {} iterations, {})\n", r,
                 bake_s, pca_ms * 1e-3, groups.size(), iterations, converged ? "converged" : "not all converged");
      for (uint32_t nd : terms) {
        if (nd > pcas[0].components) continue;
        std::vector<double> rel;
        uint64_t flips = 0, hits = 0;
        double residual = 0.0, total = 0.0;
        std::vector<double> rec(texels);
        for (size_t g = 0; g < groups.size(); ++g) {
          const bake::PcaResult& pca = pcas[g];
          const double n = double(groups[g].second - groups[g].first);
          residual += n * bake::residual_variance(pca, nd);
          // The total variance about the global mean would be larger; per-cluster totals are what
          // each cluster's PCA sees, and their sum bounds the residual ratio from above.
          total += n * pca.total_variance;
          for (uint32_t k = groups[g].first; k < groups[g].second; ++k) {
            bake::reconstruct_row(
                pca, std::span<const double>(coefficients[g]).subspan(size_t(k - groups[g].first) * pca.components, nd), rec);
            for (size_t x = 0; x < texels; ++x) {
              const double d = truth[size_t(k) * texels + x];
              const double e = decode(float(rec[x]));
              const bool truth_hit = d >= 0.0, rec_hit = e >= 0.0;
              if (truth_hit != rec_hit) ++flips;
              if (!truth_hit) continue;
              ++hits;
              if (!rec_hit) continue;
              rel.push_back(std::abs(e - d) / std::max(d, 0.01 * scale));
            }
          }
        }
        std::sort(rel.begin(), rel.end());
        double mean = 0.0;
        for (double v : rel) mean += v;
        mean /= double(std::max<size_t>(rel.size(), 1));
        const double p99 = rel.empty() ? 0.0 : rel[size_t(0.99 * double(rel.size() - 1))];
        // Storage at float32 for the whole scene (eigenvectors + mean per cluster, coefficients).
        const double eig_mb = double(groups.size()) * double(nd + 1) * texels * 4.0 / 1e6;
        const double coeff_mb = double(scene.positions.size()) * nd * 4.0 / 1e6;
        fmt::print("  {:>4} {:>4} {:>10.3e} {:>10.4f} {:>10.4f} {:>10.4f} {:>9} {:>11.2f} {:>11.2f}\n", r, nd,
                   total > 0.0 ? residual / total : 0.0, mean, p99, double(flips) / double(size_t(rows) * texels),
                   iterations, eig_mb, coeff_mb);
      }
    }
    return 0;
  });
}
