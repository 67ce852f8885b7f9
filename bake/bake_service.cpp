#include "bake/bake_service.h"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <tuple>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <system_error>

#include "bake/device_bake.h"
#include "bake/device_pca.h"
#include "bake/device_visibility.h"
#include "bake/pca.h"
#include "bake/visibility.h"
#include "core/error.h"
#include "core/hash.h"
#include "core/log.h"
#include "scene/bvh.h"
#include "scene/embree_scene.h"
#include "shared/hemisphere.h"
#include "vk/context.h"

#include <immintrin.h>

namespace sgb::bake {

namespace fs = std::filesystem;

namespace {

uint64_t float_bits(float v) {
  uint32_t b;
  std::memcpy(&b, &v, 4);
  return b;
}
uint64_t double_bits(double v) {
  uint64_t b;
  std::memcpy(&b, &v, 8);
  return b;
}

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// Reports a PCA data pass each time the rows seen add up to one more whole pass.
class ProgressRowSource final : public RowSource {
 public:
  ProgressRowSource(const RowSource& inner, std::function<void(uint64_t passes)> on_pass)
      : inner_(inner), on_pass_(std::move(on_pass)) {}
  uint64_t rows() const override { return inner_.rows(); }
  uint32_t columns() const override { return inner_.columns(); }
  std::string name() const override { return inner_.name(); }
  void visit(uint64_t first, uint64_t count, const RowBatchFn& f) const override {
    inner_.visit(first, count, f);
    rows_seen_ += count;
    const uint64_t passes = rows_seen_ / std::max<uint64_t>(1, inner_.rows());
    if (passes != passes_) {
      passes_ = passes;
      if (on_pass_) on_pass_(passes);
    }
  }

 private:
  const RowSource& inner_;
  std::function<void(uint64_t)> on_pass_;
  mutable uint64_t rows_seen_ = 0;
  mutable uint64_t passes_ = 0;
};

const char* const kSectionMean = "mean";
const char* const kSectionEigenvectors = "eigenvectors";
const char* const kSectionEigenvalues = "eigenvalues";
const char* const kSectionCoefficients = "coefficients";
const char* const kSectionTotalVariance = "total-variance";
const char* const kSectionVisibilityMean = "vis-mean";
const char* const kSectionVisibilityEigenvectors = "vis-eigenvectors";
const char* const kSectionVisibilityEigenvalues = "vis-eigenvalues";
const char* const kSectionVisibilityCoefficients = "vis-coefficients";
const char* const kSectionVisibilityTotalVariance = "vis-total-variance";
const char* const kSectionStatistics = "statistics";
const char* const kSectionShardMaps = "maps";
const char* const kSectionShardVisibility = "visibility";
constexpr uint32_t kStatisticsFields = 8;

}  // namespace

uint64_t geometry_hash(const Scene& s) {
  uint64_t h = hash_bytes(s.positions.data(), s.positions.size() * sizeof(glm::vec3), 0x5347424Bull);
  h = hash_bytes(s.normals.data(), s.normals.size() * sizeof(glm::vec3), h);
  return hash_bytes(s.triangles.data(), s.triangles.size() * sizeof(glm::uvec3), h);
}

BakeSettings resolve_settings(const Scene& scene, const BakeSettings& in) {
  BakeSettings st = in;
  const uint32_t total = uint32_t(scene.positions.size());
  std::vector<std::string> problems;
  if (st.maps.resolution == 0 || st.maps.resolution > 1024)
    problems.push_back(fmt::format("resolution {} is outside [1, 1024]", st.maps.resolution));
  if (st.vertex_end == 0) st.vertex_end = total;
  if (st.vertex_begin >= st.vertex_end || st.vertex_end > total)
    problems.push_back(fmt::format("vertex range [{}, {}) is not a non-empty range of the scene's {} vertices",
                                   in.vertex_begin, st.vertex_end, total));
  const uint64_t texels = uint64_t(st.maps.resolution) * st.maps.resolution;
  if (st.terms == 0 || (st.maps.resolution > 0 && st.terms > texels))
    problems.push_back(fmt::format("terms {} is outside [1, {}] (the texels of a {}x{} map)", st.terms, texels,
                                   st.maps.resolution, st.maps.resolution));
  if (!(st.max_residual >= 0.0 && st.max_residual < 1.0))
    problems.push_back(fmt::format("max_residual {} is outside [0, 1)", st.max_residual));
  if (st.batch_vertices == 0) problems.push_back("batch_vertices is 0");
  if (st.pca_max_iterations == 0) problems.push_back("pca_max_iterations is 0");
  if (!(st.maps.distance_scale >= 0.0f && std::isfinite(st.maps.distance_scale)))
    problems.push_back(fmt::format("distance_scale {} is not a finite value >= 0", st.maps.distance_scale));
  if (!(st.maps.normal_offset >= 0.0f && std::isfinite(st.maps.normal_offset)))
    problems.push_back(fmt::format("normal_offset {} is not a finite value >= 0", st.maps.normal_offset));
  if (st.maps.resolution > 0 && st.maps.resolution <= 1024) {
    const uint32_t r = st.maps.resolution;
    if (st.visibility_resolution == 0) st.visibility_resolution = std::min(32u, r);
    const uint32_t rv = st.visibility_resolution;
    if (rv > r || r % rv != 0)
      problems.push_back(fmt::format("visibility resolution {} does not divide the map resolution {} (use a divisor: "
                                     "a visibility texel is a block of map texels)", rv, r));
    else {
      const uint32_t tv = rv * rv;
      if (st.visibility_terms == 0) st.visibility_terms = std::min(32u, tv);
      if (st.visibility_terms > tv)
        problems.push_back(fmt::format("visibility terms {} is outside [1, {}] (the texels of a {}x{} visibility map)",
                                       st.visibility_terms, tv, rv, rv));
    }
  }
  if (!problems.empty()) {
    std::string msg = fmt::format("bake settings for {}:", scene.source.empty() ? "the scene" : scene.source);
    for (const std::string& p : problems) msg += "\n  " + p;
    throw InputError(msg);
  }
  if (st.maps.distance_scale == 0.0f) st.maps.distance_scale = default_distance_scale(scene);
  if (st.maps.normal_offset == 0.0f) st.maps.normal_offset = default_normal_offset(scene);
  return st;
}

uint64_t maps_hash(const BakeSettings& st) {
  const uint64_t fields[] = {kBakeServiceVersion,
                             kBakeFormatVersion,
                             st.maps.resolution,
                             float_bits(st.maps.distance_scale),
                             float_bits(st.maps.normal_offset),
                             st.visibility_resolution,
                             SGB_DISTANCE_ENCODING_SCALED_INVERSE,
                             SGB_HEMISPHERE_MAPPING_EQUAL_AREA};
  return hash_bytes(fields, sizeof(fields), 0x4D415053ull);
}

uint64_t parameters_hash(const BakeSettings& st) {
  // Every setting that changes the bytes of the result, and the service's version. The PCA
  // tolerances are PcaOptions' defaults (not settable here), so the version covers them.
  const uint64_t fields[] = {maps_hash(st),
                             st.terms,
                             double_bits(st.max_residual),
                             st.vertex_begin,
                             st.vertex_end,
                             st.visibility_terms,
                             st.pca_oversampling,
                             st.pca_max_iterations,
                             st.pca_seed,
                             st.store_f16 ? 1u : 0u};
  return hash_bytes(fields, sizeof(fields), 0x5041524Dull);
}

BakeParameters bake_parameters(const Scene& scene, const BakeSettings& st, uint32_t pca_terms) {
  BakeParameters p;
  p.map_resolution = st.maps.resolution;
  p.pca_terms = pca_terms;
  p.vertex_begin = st.vertex_begin;
  p.vertex_end = st.vertex_end;
  p.vertex_total = uint32_t(scene.positions.size());
  p.miss_encoding = SGB_DISTANCE_ENCODING_SCALED_INVERSE;
  p.hemisphere_mapping = SGB_HEMISPHERE_MAPPING_EQUAL_AREA;
  p.distance_scale = st.maps.distance_scale;
  p.cube_face_resolution = 0;  // maps are traced in the hemisphere's directions, no cube (NOTES.md)
  p.parameters_hash = parameters_hash(st);
  p.visibility_resolution = st.visibility_resolution;
  p.visibility_terms = st.visibility_terms;
  return p;
}

const char* to_string(Placement placement) {
  switch (placement) {
    case Placement::Auto: return "auto";
    case Placement::Host: return "host";
    case Placement::Device: return "device";
  }
  return "?";
}

const char* to_string(BakeStage stage) {
  switch (stage) {
    case BakeStage::Maps: return "maps";
    case BakeStage::Pca: return "pca";
    case BakeStage::Coefficients: return "coefficients";
    case BakeStage::Visibility: return "visibility";
  }
  return "?";
}

namespace {

// float <-> float16 for the host copy of the maps: F16C when the CPU has it (8 at a time), else
// the bake file's portable conversions (same rounding: to nearest even).
__attribute__((target("f16c,avx"))) void to_half_f16c(const float* in, uint16_t* out, size_t n) {
  size_t i = 0;
  for (; i + 8 <= n; i += 8)
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out + i),
                     _mm256_cvtps_ph(_mm256_loadu_ps(in + i), _MM_FROUND_TO_NEAREST_INT));
  for (; i < n; ++i) out[i] = *float16_from_float(in[i]);
}
__attribute__((target("f16c,avx"))) void from_half_f16c(const uint16_t* in, float* out, size_t n) {
  size_t i = 0;
  for (; i + 8 <= n; i += 8)
    _mm256_storeu_ps(out + i, _mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(in + i))));
  for (; i < n; ++i) out[i] = float_from_float16(in[i]);
}
const bool kHasF16c = __builtin_cpu_supports("f16c") && __builtin_cpu_supports("avx");

void to_half(std::span<const float> in, uint16_t* out) {
  if (kHasF16c) return to_half_f16c(in.data(), out, in.size());
  for (size_t i = 0; i < in.size(); ++i) out[i] = *float16_from_float(in[i]);  // maps hold [0, 1]
}
void from_half(const uint16_t* in, std::span<float> out) {
  if (kHasF16c) return from_half_f16c(in, out.data(), out.size());
  for (size_t i = 0; i < out.size(); ++i) out[i] = float_from_float16(in[i]);
}

// Whether the SSDF runs on the device (Placement, bake_service.h); throws InputError for a
// placement on the device that cannot be.
bool ssdf_on_device(const vk::Context* context, const BakeSettings& st) {
  const bool device_bake = context != nullptr && st.use_device;
  const bool fits = st.visibility_resolution <= SGB_BAKE_VISIBILITY_MAX_RESOLUTION;
  if (st.ssdf == Placement::Device) {
    if (!device_bake)
      throw InputError("bake: the device SSDF runs in the compute bake's graph; it needs a Vulkan device (not --device embree)");
    if (!fits)
      throw InputError(fmt::format("bake: the device SSDF handles visibility maps up to {0}x{0}, asked for {1}x{1}; use the host SSDF",
                                   SGB_BAKE_VISIBILITY_MAX_RESOLUTION, st.visibility_resolution));
    return true;
  }
  return st.ssdf == Placement::Auto && device_bake && fits && context->device_info().type != VK_PHYSICAL_DEVICE_TYPE_CPU;
}

// Lazily builds what tracing needs (the device baker or the Embree scene) once per bake.
class MapTracer {
 public:
  MapTracer(const Scene& scene, vk::Context* context, const BakeSettings& st)
      : scene_(scene),
        context_(context),
        st_(st),
        device_(context != nullptr && st.use_device),
        device_ssdf_(ssdf_on_device(context, st)) {}
  bool device() const { return device_; }
  bool device_ssdf() const { return device_ssdf_; }
  uint64_t device_peak_bytes() const { return baker_ ? baker_->memory().peak_reserved_bytes : 0; }
  // Maps of vertices [first, first + count) into out (count x T floats) and their SSDF into
  // ssdf (count x T_v): the maps on the device or with Embree, the SSDF in the same graph
  // (bake-maps, bake-visibility) when device_ssdf(), else on the host. Returns the rays traced
  // and adds the SSDF's time to ssdf_ms.
  uint64_t trace(uint32_t first, uint32_t count, std::span<float> out, std::span<float> ssdf, double& ssdf_ms) {
    const uint32_t rv = st_.visibility_resolution;
    if (device_) {
      if (!baker_) {
        bvh_ = std::make_unique<Bvh>(build_bvh(scene_.positions, scene_.triangles, bake_bvh_options()));
        baker_ = std::make_unique<DeviceMapBaker>(*context_, scene_, *bvh_);
      }
      const DeviceMapBaker::Result res =
          baker_->bake(st_.maps, first, count, out, st_.max_device_batch_bytes, device_ssdf_ ? rv : 0,
                       device_ssdf_ ? ssdf : std::span<float>());
      ssdf_ms += res.visibility_gpu_ms;
      if (!device_ssdf_) host_ssdf(out, count, ssdf, ssdf_ms);
      return res.rays;
    }
    if (!embree_) {
      embree_ = std::make_unique<EmbreeScene>(scene_.positions, scene_.triangles);
      origins_ = bake_origins(scene_, st_.maps.normal_offset);  // resolved: never 0 here
    }
    const uint64_t rays = bake_maps_embree(scene_, *embree_, st_.maps, origins_, first, count, out);
    host_ssdf(out, count, ssdf, ssdf_ms);
    return rays;
  }

 private:
  void host_ssdf(std::span<const float> maps, uint32_t count, std::span<float> ssdf, double& ssdf_ms) const {
    const auto t0 = std::chrono::steady_clock::now();
    ssdf_from_maps(maps, count, st_.maps.resolution, st_.visibility_resolution, ssdf, st_.maps.threads);
    ssdf_ms += ms_since(t0);
  }

  const Scene& scene_;
  vk::Context* context_;
  const BakeSettings& st_;
  bool device_;
  bool device_ssdf_;
  std::unique_ptr<Bvh> bvh_;
  std::unique_ptr<DeviceMapBaker> baker_;
  std::unique_ptr<EmbreeScene> embree_;
  std::vector<glm::vec3> origins_;
};

// Traces vertices [first, first + count) of the scene in batches into rows [row, row + count) of
// maps16 and ssdf; `on_batch(done)` after each batch.
struct TraceTotals {
  uint64_t rays = 0;
  double ssdf_ms = 0.0;
};
TraceTotals trace_rows(MapTracer& tracer, const BakeSettings& st, uint32_t first, uint32_t count, uint16_t* maps16,
                       float* ssdf, std::vector<float>& staging, const std::function<void(uint32_t)>& on_batch) {
  const uint32_t texels = st.maps.resolution * st.maps.resolution;
  const uint32_t vtexels = st.visibility_resolution * st.visibility_resolution;
  TraceTotals totals;
  for (uint32_t done = 0; done < count;) {
    const uint32_t n = std::min(st.batch_vertices, count - done);
    const std::span<float> dst = std::span<float>(staging).subspan(0, size_t(n) * texels);
    totals.rays += tracer.trace(first + done, n, dst, std::span<float>(ssdf + size_t(done) * vtexels, size_t(n) * vtexels),
                                totals.ssdf_ms);
    to_half(dst, maps16 + size_t(done) * texels);
    done += n;
    if (on_batch) on_batch(n);
  }
  return totals;
}

// A shard of the resolved settings' range with its header filled in and no data: its parameters
// are the bake's with N_D 0, N_V 0 and the maps hash as parameters_hash (the shard's key).
MapShard empty_shard(const Scene& scene, const BakeSettings& st) {
  MapShard shard;
  shard.geometry_hash = geometry_hash(scene);
  shard.parameters = bake_parameters(scene, st, 0);
  shard.parameters.parameters_hash = maps_hash(st);
  shard.parameters.visibility_terms = 0;
  shard.texels = st.maps.resolution * st.maps.resolution;
  shard.visibility_texels = st.visibility_resolution * st.visibility_resolution;
  return shard;
}

BakeSettings with_range(BakeSettings st, uint32_t begin, uint32_t end) {
  st.vertex_begin = begin;
  st.vertex_end = end;
  return st;
}

PcaOptions pca_options(const BakeSettings& st, uint32_t components, bool device) {
  PcaOptions opts;
  opts.components = components;
  // The device's block holds at most SGB_PCA_MAX_BLOCK vectors (bake/device_pca.h).
  const uint32_t max_block = SGB_PCA_MAX_BLOCK;
  opts.oversampling = device ? std::min(st.pca_oversampling, max_block - std::min(components, max_block))
                             : st.pca_oversampling;
  opts.max_iterations = st.pca_max_iterations;
  opts.seed = st.pca_seed;
  opts.threads = st.maps.threads;
  return opts;
}

// Step 6: reconstruction error on evenly spaced vertices.
BakeStatistics measure_statistics(const Scene& scene, const BakeSettings& st, const BakeOutputs& o,
                                  const std::vector<uint16_t>& maps16, const std::vector<float>& ssdf) {
  BakeStatistics stats;
  const uint32_t V = o.vertices, T = o.texels, nd = o.terms;
  const uint32_t n = std::min(V, kStatisticsVertices);
  stats.sampled_vertices = n;
  const float scale = st.maps.distance_scale;
  const float miss_below = gpu::sgb_miss_threshold(scale, glm::length(scene.bounds_max - scene.bounds_min));
  std::vector<double> rel;
  uint64_t flips = 0, vis_flips = 0, flips_by_vis = 0;
  std::vector<float> truth(T);
  const VisibilityBake& vis = o.visibility;
  const uint32_t r = st.maps.resolution, rv = vis.resolution, f = r / rv;  // resolve_settings: R_v divides R
  std::vector<float> ssdf_rec(vis.texels);
  for (uint32_t i = 0; i < n; ++i) {
    const uint32_t v = uint32_t(uint64_t(i) * V / n);
    from_half(maps16.data() + size_t(v) * T, truth);
    for (uint32_t t = 0; t < vis.texels; ++t) {
      float a = vis.mean[t];
      for (uint32_t j = 0; j < vis.terms; ++j)
        a += vis.coefficients[size_t(v) * vis.terms + j] * vis.eigenvectors[size_t(j) * vis.texels + t];
      ssdf_rec[t] = a;
      const bool visible = !std::signbit(ssdf[size_t(v) * vis.texels + t]);
      if (visible != (a > 0.0f)) ++vis_flips;
    }
    for (uint32_t t = 0; t < T; ++t) {
      const uint32_t coarse = (t / r / f) * rv + (t % r) / f;
      if ((truth[t] > 0.0f) != (ssdf_rec[coarse] <= 0.0f)) ++flips_by_vis;
      float y = o.mean[t];
      for (uint32_t j = 0; j < nd; ++j) y += o.coefficients[size_t(v) * nd + j] * o.eigenvectors[size_t(j) * T + t];
      const float d = truth[t] > 0.0f ? gpu::sgb_decode_distance(truth[t], scale, 0.0f) : -1.0f;
      const float e = gpu::sgb_decode_distance(y, scale, miss_below);
      if ((d >= 0.0f) != (e >= 0.0f)) ++flips;
      if (d >= 0.0f && e >= 0.0f) rel.push_back(std::abs(double(e) - d) / std::max(double(d), 0.01 * scale));
    }
  }
  if (!rel.empty()) {
    double sum = 0.0;
    for (double x : rel) sum += x;
    stats.mean_relative_error = sum / double(rel.size());
    const auto quantile = [&](double q) {
      const size_t k = size_t(q * double(rel.size() - 1));
      std::nth_element(rel.begin(), rel.begin() + k, rel.end());
      return rel[k];
    };
    stats.p99_relative_error = quantile(0.99);
    stats.median_relative_error = quantile(0.5);
    stats.within_10_percent = double(std::count_if(rel.begin(), rel.end(), [](double x) { return x <= 0.1; })) /
                              double(rel.size());
  }
  stats.class_flips = n ? double(flips) / (double(n) * T) : 0.0;
  stats.visibility_sign_flips = n ? double(vis_flips) / (double(n) * vis.texels) : 0.0;
  stats.class_flips_by_visibility = n ? double(flips_by_vis) / (double(n) * T) : 0.0;
  return stats;
}

}  // namespace

MapShard run_shard(const Scene& scene, vk::Context* context, const BakeSettings& settings,
                   const BakeProgressFn& progress) {
  const BakeSettings st = resolve_settings(scene, settings);
  const auto t0 = std::chrono::steady_clock::now();
  const uint32_t count = st.vertex_end - st.vertex_begin;
  MapShard shard = empty_shard(scene, st);
  shard.maps.resize(size_t(count) * shard.texels);
  shard.visibility.resize(size_t(count) * shard.visibility_texels);
  MapTracer tracer(scene, context, st);
  shard.device_bake = tracer.device();
  shard.device_ssdf = tracer.device_ssdf();
  std::vector<float> staging(size_t(std::min(st.batch_vertices, count)) * shard.texels);
  uint32_t done = 0;
  if (progress) progress({BakeStage::Maps, 0, count, 0.0});
  const TraceTotals totals =
      trace_rows(tracer, st, st.vertex_begin, count, shard.maps.data(), shard.visibility.data(), staging, [&](uint32_t n) {
        done += n;
        if (progress) progress({BakeStage::Maps, done, count, ms_since(t0)});
      });
  shard.rays = totals.rays;
  shard.ssdf_ms = totals.ssdf_ms;
  shard.maps_ms = ms_since(t0);
  return shard;
}

void write_shard(const std::string& path, const MapShard& shard) {
  BakeFileHeader header;
  header.geometry_hash = shard.geometry_hash;
  header.parameters = shard.parameters;
  BakeSection maps{kSectionShardMaps, ElementType::F16, shard.vertex_count(), shard.texels, {}};
  maps.bytes.resize(shard.maps.size() * sizeof(uint16_t));
  std::memcpy(maps.bytes.data(), shard.maps.data(), maps.bytes.size());  // little-endian hosts only (x86-64)
  write_bake_file(path, header,
                  {std::move(maps), make_float_section(kSectionShardVisibility, ElementType::F32, shard.visibility,
                                                       shard.vertex_count(), shard.visibility_texels)});
}

MapShard read_shard(const std::string& path, const Scene& scene, const BakeSettings& settings) {
  const BakeSettings st = resolve_settings(scene, settings);
  const uint32_t count = st.vertex_end - st.vertex_begin;
  MapShard shard = empty_shard(scene, st);
  BakeExpectation ex;
  ex.geometry_hash = shard.geometry_hash;
  ex.parameters = shard.parameters;
  ex.sections = {{kSectionShardMaps, ElementType::F16, count, shard.texels, false},
                 {kSectionShardVisibility, ElementType::F32, count, shard.visibility_texels, false}};
  BakeFile file = read_bake_file(path, ex);  // the header equals `ex`'s, checked bit for bit
  const BakeSection& maps = file.section(kSectionShardMaps);
  shard.maps.resize(maps.bytes.size() / sizeof(uint16_t));
  std::memcpy(shard.maps.data(), maps.bytes.data(), maps.bytes.size());
  shard.visibility = section_floats(file.section(kSectionShardVisibility));
  return shard;
}

BakeOutputs run_bake(const Scene& scene, vk::Context* context, const BakeSettings& settings,
                     const BakeProgressFn& progress, const BakeCache* shards) {
  const BakeSettings st = resolve_settings(scene, settings);
  const uint32_t vertices = uint32_t(scene.positions.size());
  if (st.vertex_begin != 0 || st.vertex_end != vertices)
    throw InputError(fmt::format("bake: the vertex range [{}, {}) is part of the scene's {} vertices; a partial range "
                                 "is a shard (run_shard, `bake --vertices`), and the PCA needs every vertex",
                                 st.vertex_begin, st.vertex_end, vertices));
  const auto t_start = std::chrono::steady_clock::now();
  const uint32_t texels = st.maps.resolution * st.maps.resolution;
  const uint32_t vtexels = st.visibility_resolution * st.visibility_resolution;
  BakeOutputs out;
  out.geometry_hash = geometry_hash(scene);
  out.vertices = vertices;
  out.texels = texels;
  const bool fits_device = std::max(st.terms, st.visibility_terms) <= uint32_t(SGB_PCA_MAX_BLOCK);
  ssdf_on_device(context, st);  // a bad placement fails here, before any work
  if (st.pca == Placement::Device && (!context || !fits_device))
    throw InputError(context ? fmt::format("bake: the device PCA holds at most {} terms, asked for {}; use the host PCA",
                                           SGB_PCA_MAX_BLOCK, std::max(st.terms, st.visibility_terms))
                             : std::string("bake: the device PCA needs a Vulkan device (not --device embree)"));
  out.device_pca = st.pca == Placement::Device ||
                   (st.pca == Placement::Auto && context && st.use_device && fits_device &&
                    context->device_info().type != VK_PHYSICAL_DEVICE_TYPE_CPU);

  // 1. Maps and visibility of every vertex into host memory: from shards where the cache has
  // them, traced batch by batch elsewhere.
  auto t0 = std::chrono::steady_clock::now();
  std::vector<uint16_t> maps16(size_t(vertices) * texels);
  std::vector<float> ssdf(size_t(vertices) * vtexels);
  std::vector<float> staging(size_t(std::min(st.batch_vertices, vertices)) * texels);
  out.maps_peak_bytes = uint64_t(maps16.size()) * sizeof(uint16_t) + uint64_t(staging.size()) * sizeof(float);
  {
    MapTracer tracer(scene, context, st);
    out.device_bake = tracer.device();
    out.device_ssdf = tracer.device_ssdf();
    std::vector<BakeCache::ShardEntry> entries;
    if (shards) entries = shards->list_shards(scene, st);
    uint32_t done = 0;
    const auto report = [&](uint32_t n) {
      done += n;
      if (progress) progress({BakeStage::Maps, done, vertices, ms_since(t0)});
    };
    report(0);
    for (uint32_t cursor = 0; cursor < vertices;) {
      // The shard that covers the cursor and reaches furthest; a bad one is warned about and dropped.
      std::optional<MapShard> shard;
      while (!shard) {
        auto best = entries.end();
        for (auto it = entries.begin(); it != entries.end(); ++it)
          if (it->vertex_begin <= cursor && cursor < it->vertex_end &&
              (best == entries.end() || it->vertex_end > best->vertex_end))
            best = it;
        if (best == entries.end()) break;
        try {
          shard = read_shard(best->path, scene, with_range(st, best->vertex_begin, best->vertex_end));
        } catch (const BakeFileError& e) {
          log_warning(fmt::format("bake cache: shard {}: {}; tracing its vertices again", best->path, e.what()));
          entries.erase(best);
        }
      }
      if (shard) {
        const uint32_t b = shard->parameters.vertex_begin, e = shard->parameters.vertex_end;
        const size_t skip = cursor - b, n = e - cursor;
        std::copy_n(shard->maps.begin() + skip * texels, n * texels, maps16.begin() + size_t(cursor) * texels);
        std::copy_n(shard->visibility.begin() + skip * vtexels, n * vtexels, ssdf.begin() + size_t(cursor) * vtexels);
        out.shard_vertices += uint32_t(n);
        ++out.shards_used;
        cursor = e;
        report(uint32_t(n));
        continue;
      }
      // Trace up to the next shard, in checkpoint pieces when asked.
      uint32_t next = vertices;
      for (const auto& entry : entries)
        if (entry.vertex_begin > cursor) next = std::min(next, entry.vertex_begin);
      const uint32_t piece = shards && st.checkpoint_vertices > 0 ? st.checkpoint_vertices : next - cursor;
      for (uint32_t b = cursor; b < next;) {
        const uint32_t n = std::min(piece, next - b);
        const TraceTotals totals = trace_rows(tracer, st, b, n, maps16.data() + size_t(b) * texels,
                                              ssdf.data() + size_t(b) * vtexels, staging, report);
        out.rays += totals.rays;
        out.times.ssdf_ms += totals.ssdf_ms;
        if (shards && st.checkpoint_vertices > 0 && n < vertices) {
          const BakeSettings range = with_range(st, b, b + n);
          MapShard ckpt = empty_shard(scene, range);
          ckpt.maps.assign(maps16.begin() + size_t(b) * texels, maps16.begin() + size_t(b + n) * texels);
          ckpt.visibility.assign(ssdf.begin() + size_t(b) * vtexels, ssdf.begin() + size_t(b + n) * vtexels);
          shards->store_shard(scene, range, ckpt, true);
        }
        b += n;
      }
      cursor = next;
    }
    out.device_peak_bytes = tracer.device_peak_bytes();
  }
  staging = {};
  vk::MemoryStats pca_memory;
  DevicePcaSettings device_pca_settings;
  device_pca_settings.memory = &pca_memory;
  const auto note_pca_memory = [&] { out.device_peak_bytes = std::max(out.device_peak_bytes, pca_memory.peak_reserved_bytes); };
  out.times.maps_ms = ms_since(t0);

  // 2. PCA of the maps.
  t0 = std::chrono::steady_clock::now();
  const GeneratedRowSource matrix(
      vertices, texels, [&](uint64_t row, std::span<float> values) { from_half(maps16.data() + row * texels, values); },
      256, "distance maps (float16)");
  const uint64_t max_passes = uint64_t(st.pca_max_iterations) + 1;
  if (progress) progress({BakeStage::Pca, 0, max_passes, 0.0});
  const ProgressRowSource watched(matrix, [&](uint64_t passes) {
    if (progress) progress({BakeStage::Pca, passes, max_passes, ms_since(t0)});
  });
  const PcaOptions options = pca_options(st, st.terms, out.device_pca);
  const PcaResult pca =
      out.device_pca ? device_pca_power_iteration(*context, watched, options, device_pca_settings)
                     : pca_power_iteration(watched, options);
  note_pca_memory();
  out.pca_iterations = pca.iterations;
  out.pca_converged = pca.converged;
  out.times.pca_ms = ms_since(t0);

  // 3. Coefficients of every vertex.
  t0 = std::chrono::steady_clock::now();
  if (progress) progress({BakeStage::Coefficients, 0, 1, 0.0});
  const std::vector<double> coefficients = out.device_pca
                                               ? device_project_rows(*context, pca, matrix, st.terms, device_pca_settings)
                                               : project_rows(pca, matrix, st.terms, st.maps.threads);
  note_pca_memory();
  out.times.coefficients_ms = ms_since(t0);
  if (progress) progress({BakeStage::Coefficients, 1, 1, out.times.coefficients_ms});

  // 4. N_D, and the outputs cut to it.
  uint32_t nd = st.terms;
  if (st.max_residual > 0.0) nd = std::max(1u, components_for_residual(pca, st.max_residual).value_or(st.terms));
  out.terms = nd;
  out.mean = to_float32(pca.mean);
  out.eigenvectors = to_float32(std::span<const double>(pca.eigenvectors).subspan(0, size_t(nd) * texels));
  out.eigenvalues = to_float32(std::span<const double>(pca.eigenvalues).subspan(0, nd));
  out.coefficients.resize(size_t(vertices) * nd);
  for (size_t v = 0; v < vertices; ++v)
    for (size_t j = 0; j < nd; ++j) out.coefficients[v * nd + j] = float(coefficients[v * st.terms + j]);
  out.total_variance = pca.total_variance;
  out.residual_ratio = residual_variance_ratio(pca, nd);
  out.explained_variance = 1.0 - out.residual_ratio;

  // 5. The visibility's PCA and coefficients.
  t0 = std::chrono::steady_clock::now();
  if (progress) progress({BakeStage::Visibility, 0, 1, 0.0});
  {
    const MatrixRowSource vis_matrix(vertices, vtexels, ssdf, "visibility (SSDF) maps");
    const PcaOptions voptions = pca_options(st, st.visibility_terms, out.device_pca);
    const PcaResult vpca = out.device_pca ? device_pca_power_iteration(*context, vis_matrix, voptions, device_pca_settings)
                                          : pca_power_iteration(vis_matrix, voptions);
    note_pca_memory();
    const std::vector<double> vcoeff =
        out.device_pca ? device_project_rows(*context, vpca, vis_matrix, st.visibility_terms, device_pca_settings)
                       : project_rows(vpca, vis_matrix, st.visibility_terms, st.maps.threads);
    note_pca_memory();
    VisibilityBake& vis = out.visibility;
    vis.resolution = st.visibility_resolution;
    vis.texels = vtexels;
    vis.terms = st.visibility_terms;
    vis.mean = to_float32(vpca.mean);
    vis.eigenvectors = to_float32(vpca.eigenvectors);
    vis.eigenvalues = to_float32(vpca.eigenvalues);
    vis.coefficients = to_float32(vcoeff);
    vis.total_variance = vpca.total_variance;
    vis.explained_variance = 1.0 - residual_variance_ratio(vpca, vis.terms);
  }
  out.times.visibility_ms = ms_since(t0);
  if (progress) progress({BakeStage::Visibility, 1, 1, out.times.visibility_ms});

  // 6. Statistics.
  t0 = std::chrono::steady_clock::now();
  out.statistics = measure_statistics(scene, st, out, maps16, ssdf);
  out.times.statistics_ms = ms_since(t0);
  out.parameters = bake_parameters(scene, st, nd);
  out.times.total_ms = ms_since(t_start);
  return out;
}

std::vector<BakeSection> bake_sections(const BakeOutputs& o, bool f16) {
  const ElementType storage = f16 ? ElementType::F16 : ElementType::F32;
  const float total = float(o.total_variance);
  const VisibilityBake& v = o.visibility;
  const float vtotal = float(v.total_variance);
  const BakeStatistics& s = o.statistics;
  const float stats[kStatisticsFields] = {float(s.sampled_vertices),     float(s.mean_relative_error),
                                          float(s.median_relative_error), float(s.p99_relative_error),
                                          float(s.within_10_percent),     float(s.class_flips),
                                          float(s.visibility_sign_flips), float(s.class_flips_by_visibility)};
  return {make_float_section(kSectionMean, storage, o.mean, 1, o.texels),
          make_float_section(kSectionEigenvectors, storage, o.eigenvectors, o.terms, o.texels),
          make_float_section(kSectionEigenvalues, ElementType::F32, o.eigenvalues, 1, o.terms),
          make_float_section(kSectionCoefficients, storage, o.coefficients, o.vertices, o.terms),
          make_float_section(kSectionTotalVariance, ElementType::F32, std::span<const float>(&total, 1), 1, 1),
          make_float_section(kSectionVisibilityMean, storage, v.mean, 1, v.texels),
          make_float_section(kSectionVisibilityEigenvectors, storage, v.eigenvectors, v.terms, v.texels),
          make_float_section(kSectionVisibilityEigenvalues, ElementType::F32, v.eigenvalues, 1, v.terms),
          make_float_section(kSectionVisibilityCoefficients, storage, v.coefficients, o.vertices, v.terms),
          make_float_section(kSectionVisibilityTotalVariance, ElementType::F32, std::span<const float>(&vtotal, 1), 1, 1),
          make_float_section(kSectionStatistics, ElementType::F32, stats, 1, kStatisticsFields)};
}

void write_bake(const std::string& path, const BakeOutputs& o, bool store_f16) {
  BakeFileHeader header;
  header.geometry_hash = o.geometry_hash;
  header.parameters = o.parameters;
  write_bake_file(path, header, bake_sections(o, store_f16));
}

BakeOutputs read_bake(const std::string& path, const Scene& scene, const BakeSettings& settings) {
  const BakeSettings st = resolve_settings(scene, settings);
  const uint32_t vertices = st.vertex_end - st.vertex_begin;
  const uint32_t texels = st.maps.resolution * st.maps.resolution;
  const uint32_t vtexels = st.visibility_resolution * st.visibility_resolution;
  const uint32_t nv = st.visibility_terms;
  const BakeParameters expected = bake_parameters(scene, st, st.terms);
  BakeExpectation ex;
  ex.geometry_hash = geometry_hash(scene);
  // With max_residual, N_D is known only after the bake: compare everything else below.
  if (st.max_residual == 0.0) ex.parameters = expected;
  ex.sections = {{kSectionMean, ElementType::F32, 1, texels, true},
                 {kSectionEigenvectors, ElementType::F32, std::nullopt, texels, true},
                 {kSectionEigenvalues, ElementType::F32, 1, std::nullopt, false},
                 {kSectionCoefficients, ElementType::F32, vertices, std::nullopt, true},
                 {kSectionTotalVariance, ElementType::F32, 1, 1, false},
                 {kSectionVisibilityMean, ElementType::F32, 1, vtexels, true},
                 {kSectionVisibilityEigenvectors, ElementType::F32, nv, vtexels, true},
                 {kSectionVisibilityEigenvalues, ElementType::F32, 1, nv, false},
                 {kSectionVisibilityCoefficients, ElementType::F32, vertices, nv, true},
                 {kSectionVisibilityTotalVariance, ElementType::F32, 1, 1, false},
                 {kSectionStatistics, ElementType::F32, 1, kStatisticsFields, false}};
  const BakeFile file = read_bake_file(path, ex);
  const BakeParameters& p = file.header.parameters;
  if (st.max_residual > 0.0) {
    BakeParameters same_terms = expected;
    same_terms.pca_terms = p.pca_terms;
    if (std::memcmp(&same_terms, &p, sizeof(p)) != 0 || p.pca_terms == 0 || p.pca_terms > st.terms)
      throw BakeFileError(BakeFileErrorKind::ParameterMismatch, path, "",
                          fmt::format("made with {}, expected {} with pca_terms in [1, {}]", to_string(p),
                                      to_string(expected), st.terms));
  }
  const uint32_t nd = p.pca_terms;
  const auto check = [&](const char* name, uint64_t rows, uint64_t columns) {
    const BakeSection& s = file.section(name);
    if (s.rows != rows || s.columns != columns)
      throw BakeFileError(BakeFileErrorKind::SectionMismatch, path, name,
                          fmt::format("is {} x {}, but pca_terms = {} needs {} x {}", s.rows, s.columns, nd, rows, columns));
  };
  check(kSectionEigenvectors, nd, texels);
  check(kSectionEigenvalues, 1, nd);
  check(kSectionCoefficients, vertices, nd);

  BakeOutputs o;
  o.geometry_hash = file.header.geometry_hash;
  o.parameters = p;
  o.vertices = vertices;
  o.texels = texels;
  o.terms = nd;
  o.mean = section_floats(file.section(kSectionMean));
  o.eigenvectors = section_floats(file.section(kSectionEigenvectors));
  o.eigenvalues = section_floats(file.section(kSectionEigenvalues));
  o.coefficients = section_floats(file.section(kSectionCoefficients));
  o.total_variance = section_floats(file.section(kSectionTotalVariance))[0];
  VisibilityBake& v = o.visibility;
  v.resolution = st.visibility_resolution;
  v.texels = vtexels;
  v.terms = nv;
  v.mean = section_floats(file.section(kSectionVisibilityMean));
  v.eigenvectors = section_floats(file.section(kSectionVisibilityEigenvectors));
  v.eigenvalues = section_floats(file.section(kSectionVisibilityEigenvalues));
  v.coefficients = section_floats(file.section(kSectionVisibilityCoefficients));
  v.total_variance = section_floats(file.section(kSectionVisibilityTotalVariance))[0];
  double vexplained = 0.0;
  for (float e : v.eigenvalues) vexplained += e;
  v.explained_variance = v.total_variance > 0.0 ? std::min(1.0, vexplained / v.total_variance) : 1.0;
  const std::vector<float> stats = section_floats(file.section(kSectionStatistics));
  o.statistics = {uint32_t(stats[0]), stats[1], stats[2], stats[3], stats[4], stats[5], stats[6], stats[7]};
  double explained = 0.0;
  for (float e : o.eigenvalues) explained += e;
  o.explained_variance = o.total_variance > 0.0 ? std::min(1.0, explained / o.total_variance) : 1.0;
  o.residual_ratio = 1.0 - o.explained_variance;
  o.from_cache = true;
  return o;
}

std::string default_bake_cache_dir() {
  if (const char* d = std::getenv("SGB_CACHE_DIR"); d && *d) return (fs::path(d) / "bake").string();
  if (const char* d = std::getenv("XDG_CACHE_HOME"); d && *d) return (fs::path(d) / "sgbounce" / "bake").string();
  if (const char* d = std::getenv("HOME"); d && *d) return (fs::path(d) / ".cache" / "sgbounce" / "bake").string();
  return (fs::temp_directory_path() / "sgbounce-cache" / "bake").string();
}

BakeCache::BakeCache(std::string dir) : dir_(std::move(dir)) {}

std::string BakeCache::path_for(const Scene& scene, const BakeSettings& settings) const {
  const BakeSettings st = resolve_settings(scene, settings);
  return (fs::path(dir_) / fmt::format("{:016x}-{:016x}.sgbbake", geometry_hash(scene), parameters_hash(st))).string();
}

std::optional<BakeOutputs> BakeCache::load(const Scene& scene, const BakeSettings& settings) const {
  const std::string path = path_for(scene, settings);
  try {
    return read_bake(path, scene, settings);
  } catch (const BakeFileError& e) {
    switch (e.kind()) {
      case BakeFileErrorKind::Missing:
      case BakeFileErrorKind::GeometryMismatch:
      case BakeFileErrorKind::ParameterMismatch: return std::nullopt;  // another scene or setting: a plain miss
      case BakeFileErrorKind::VersionMismatch:
        log_info(fmt::format("bake cache: {}; baking again", e.what()));
        return std::nullopt;
      case BakeFileErrorKind::Corrupt:
      case BakeFileErrorKind::SectionMismatch:
        log_warning(fmt::format("bake cache: {}; baking again", e.what()));
        return std::nullopt;
      case BakeFileErrorKind::Unreadable: throw;
    }
    throw;
  }
}

uint32_t BakeCache::remove_stale_temporaries(double min_age_s) const {
  std::error_code ec;
  if (!fs::is_directory(dir_, ec)) return 0;
  uint32_t removed = 0;
  const auto now = fs::file_time_type::clock::now();
  for (fs::directory_iterator it(dir_, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.find(".tmp-") == std::string::npos) continue;
    std::error_code e2;
    if (!it->is_regular_file(e2)) continue;
    const auto written = fs::last_write_time(it->path(), e2);
    if (e2) continue;
    const double age_s = std::chrono::duration<double>(now - written).count();
    // A writer that is still running touches its file; only an old one was left by a killed bake.
    if (age_s >= min_age_s && fs::remove(it->path(), e2)) ++removed;
  }
  return removed;
}

std::string BakeCache::store(const Scene& scene, const BakeSettings& settings, const BakeOutputs& outputs) const {
  std::error_code ec;
  fs::create_directories(dir_, ec);
  if (ec) throw Error(fmt::format("bake cache: cannot create the folder {}: {}. Choose another with --cache or SGB_CACHE_DIR",
                                  dir_, ec.message()));
  if (const uint32_t n = remove_stale_temporaries(); n > 0)
    log_info(fmt::format("bake cache: removed {} stale temporary file{} left by killed bakes in {}", n, n == 1 ? "" : "s", dir_));
  const std::string path = path_for(scene, settings);
  write_bake(path, outputs, settings.store_f16);
  return path;
}

std::string BakeCache::shard_path_for(const Scene& scene, const BakeSettings& settings, bool checkpoint) const {
  const BakeSettings st = resolve_settings(scene, settings);
  return (fs::path(dir_) / fmt::format("{:016x}-{:016x}-{}-{}{}.sgbshard", geometry_hash(scene), maps_hash(st),
                                       st.vertex_begin, st.vertex_end, checkpoint ? ".ckpt" : ""))
      .string();
}

std::optional<MapShard> BakeCache::load_shard(const Scene& scene, const BakeSettings& settings) const {
  for (bool checkpoint : {false, true}) {
    const std::string path = shard_path_for(scene, settings, checkpoint);
    try {
      return read_shard(path, scene, settings);
    } catch (const BakeFileError& e) {
      if (e.kind() == BakeFileErrorKind::Unreadable) throw;
      if (e.kind() == BakeFileErrorKind::Corrupt || e.kind() == BakeFileErrorKind::SectionMismatch)
        log_warning(fmt::format("bake cache: {}; tracing the shard again", e.what()));
    }
  }
  return std::nullopt;
}

std::string BakeCache::store_shard(const Scene& scene, const BakeSettings& settings, const MapShard& shard,
                                   bool checkpoint) const {
  std::error_code ec;
  fs::create_directories(dir_, ec);
  if (ec) throw Error(fmt::format("bake cache: cannot create the folder {}: {}. Choose another with --cache or SGB_CACHE_DIR",
                                  dir_, ec.message()));
  const std::string path = shard_path_for(scene, settings, checkpoint);
  write_shard(path, shard);
  return path;
}

std::vector<BakeCache::ShardEntry> BakeCache::list_shards(const Scene& scene, const BakeSettings& settings) const {
  const BakeSettings st = resolve_settings(scene, settings);
  const std::string prefix = fmt::format("{:016x}-{:016x}-", geometry_hash(scene), maps_hash(st));
  std::vector<ShardEntry> entries;
  std::error_code ec;
  if (!fs::is_directory(dir_, ec)) return entries;
  for (fs::directory_iterator it(dir_, ec), end; !ec && it != end; it.increment(ec)) {
    std::string name = it->path().filename().string();
    if (name.size() <= prefix.size() || name.compare(0, prefix.size(), prefix) != 0) continue;
    std::string_view rest = std::string_view(name).substr(prefix.size());
    ShardEntry entry;
    if (rest.ends_with(".ckpt.sgbshard")) {
      rest.remove_suffix(std::string_view(".ckpt.sgbshard").size());
      entry.checkpoint = true;
    } else if (rest.ends_with(".sgbshard")) {
      rest.remove_suffix(std::string_view(".sgbshard").size());
    } else {
      continue;
    }
    const size_t dash = rest.find('-');
    if (dash == std::string_view::npos) continue;
    const auto number = [](std::string_view t, uint32_t& v) {
      const auto r = std::from_chars(t.data(), t.data() + t.size(), v);
      return !t.empty() && r.ec == std::errc() && r.ptr == t.data() + t.size();
    };
    if (!number(rest.substr(0, dash), entry.vertex_begin) || !number(rest.substr(dash + 1), entry.vertex_end) ||
        entry.vertex_begin >= entry.vertex_end || entry.vertex_end > scene.positions.size())
      continue;
    entry.path = it->path().string();
    entries.push_back(std::move(entry));
  }
  std::sort(entries.begin(), entries.end(), [](const ShardEntry& a, const ShardEntry& b) {
    return std::tie(a.vertex_begin, a.vertex_end, a.checkpoint) < std::tie(b.vertex_begin, b.vertex_end, b.checkpoint);
  });
  return entries;
}

uint32_t BakeCache::remove_checkpoints(const Scene& scene, const BakeSettings& settings) const {
  uint32_t removed = 0;
  for (const ShardEntry& e : list_shards(scene, settings)) {
    std::error_code ec;
    if (e.checkpoint && fs::remove(e.path, ec)) ++removed;
  }
  return removed;
}

BakeOutputs load_or_bake(const BakeCache& cache, const Scene& scene, vk::Context* context, const BakeSettings& settings,
                         const BakeProgressFn& progress, bool* hit) {
  if (std::optional<BakeOutputs> cached = cache.load(scene, settings)) {
    if (hit) *hit = true;
    return std::move(*cached);
  }
  if (hit) *hit = false;
  BakeOutputs out = run_bake(scene, context, settings, progress, &cache);
  cache.store(scene, settings, out);
  cache.remove_checkpoints(scene, settings);
  return out;
}

}  // namespace sgb::bake
