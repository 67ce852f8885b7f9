#include "bake/bake_service.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <system_error>

#include "bake/device_bake.h"
#include "bake/pca.h"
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
  if (!problems.empty()) {
    std::string msg = fmt::format("bake settings for {}:", scene.source.empty() ? "the scene" : scene.source);
    for (const std::string& p : problems) msg += "\n  " + p;
    throw InputError(msg);
  }
  if (st.maps.distance_scale == 0.0f) st.maps.distance_scale = default_distance_scale(scene);
  if (st.maps.normal_offset == 0.0f) st.maps.normal_offset = default_normal_offset(scene);
  return st;
}

uint64_t parameters_hash(const BakeSettings& st) {
  // Every setting that changes the bytes of the result, and the service's version. The PCA
  // tolerances are PcaOptions' defaults (not settable here), so the version covers them.
  const uint64_t fields[] = {kBakeServiceVersion,
                             kBakeFormatVersion,
                             st.maps.resolution,
                             float_bits(st.maps.distance_scale),
                             float_bits(st.maps.normal_offset),
                             st.terms,
                             double_bits(st.max_residual),
                             st.vertex_begin,
                             st.vertex_end,
                             st.pca_oversampling,
                             st.pca_max_iterations,
                             st.pca_seed,
                             st.store_f16 ? 1u : 0u,
                             st.maps_f16 ? 1u : 0u,
                             SGB_DISTANCE_ENCODING_SCALED_INVERSE,
                             SGB_HEMISPHERE_MAPPING_EQUAL_AREA};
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
  return p;
}

const char* to_string(BakeStage stage) {
  switch (stage) {
    case BakeStage::Maps: return "maps";
    case BakeStage::Pca: return "pca";
    case BakeStage::Coefficients: return "coefficients";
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

}  // namespace

BakeOutputs run_bake(const Scene& scene, vk::Context* context, const BakeSettings& settings,
                     const BakeProgressFn& progress) {
  const BakeSettings st = resolve_settings(scene, settings);
  const auto t_start = std::chrono::steady_clock::now();
  const uint32_t vertices = st.vertex_end - st.vertex_begin;
  const uint32_t texels = st.maps.resolution * st.maps.resolution;
  BakeOutputs out;
  out.geometry_hash = geometry_hash(scene);
  out.vertices = vertices;
  out.texels = texels;

  // 1. Maps of the whole range into host memory, batch by batch.
  auto t0 = std::chrono::steady_clock::now();
  // float32, or float16 with a float32 staging buffer of one batch.
  std::vector<float> maps(st.maps_f16 ? size_t(std::min(st.batch_vertices, vertices)) * texels : size_t(vertices) * texels);
  std::vector<uint16_t> maps16(st.maps_f16 ? size_t(vertices) * texels : 0);
  out.maps_peak_bytes = uint64_t(maps.size()) * sizeof(float) + uint64_t(maps16.size()) * sizeof(uint16_t);
  {
    std::unique_ptr<DeviceMapBaker> device;
    std::unique_ptr<Bvh> bvh;
    std::unique_ptr<EmbreeScene> embree;
    out.device_bake = context != nullptr && st.use_device;
    if (out.device_bake) {
      bvh = std::make_unique<Bvh>(build_bvh(scene.positions, scene.triangles));
      device = std::make_unique<DeviceMapBaker>(*context, scene, *bvh);
    } else {
      embree = std::make_unique<EmbreeScene>(scene.positions, scene.triangles);
    }
    if (progress) progress({BakeStage::Maps, 0, vertices, ms_since(t0)});
    for (uint32_t done = 0; done < vertices;) {
      const uint32_t count = std::min(st.batch_vertices, vertices - done);
      const std::span<float> dst =
          std::span<float>(maps).subspan(st.maps_f16 ? 0 : size_t(done) * texels, size_t(count) * texels);
      if (device) out.rays += device->bake(st.maps, st.vertex_begin + done, count, dst, st.max_device_batch_bytes).rays;
      else out.rays += bake_maps_embree(scene, *embree, st.maps, st.vertex_begin + done, count, dst);
      if (st.maps_f16) to_half(dst, maps16.data() + size_t(done) * texels);
      done += count;
      if (progress) progress({BakeStage::Maps, done, vertices, ms_since(t0)});
    }
  }
  out.times.maps_ms = ms_since(t0);

  // 2. PCA of the maps.
  t0 = std::chrono::steady_clock::now();
  std::unique_ptr<RowSource> matrix_source;
  if (st.maps_f16) {
    maps = {};  // the staging buffer is not needed any more
    matrix_source = std::make_unique<GeneratedRowSource>(
        vertices, texels,
        [&](uint64_t row, std::span<float> values) { from_half(maps16.data() + row * texels, values); }, 256,
        "distance maps (float16)");
  } else {
    matrix_source = std::make_unique<MatrixRowSource>(vertices, texels, maps, "distance maps");
  }
  const RowSource& matrix = *matrix_source;
  PcaOptions opts;
  opts.components = st.terms;
  opts.oversampling = st.pca_oversampling;
  opts.max_iterations = st.pca_max_iterations;
  opts.seed = st.pca_seed;
  opts.threads = st.maps.threads;
  const uint64_t max_passes = uint64_t(st.pca_max_iterations) + 1;
  if (progress) progress({BakeStage::Pca, 0, max_passes, 0.0});
  const ProgressRowSource watched(matrix, [&](uint64_t passes) {
    if (progress) progress({BakeStage::Pca, passes, max_passes, ms_since(t0)});
  });
  const PcaResult pca = pca_power_iteration(watched, opts);
  out.pca_iterations = pca.iterations;
  out.pca_converged = pca.converged;
  out.times.pca_ms = ms_since(t0);

  // 3. Coefficients of every vertex.
  t0 = std::chrono::steady_clock::now();
  if (progress) progress({BakeStage::Coefficients, 0, 1, 0.0});
  const std::vector<double> coefficients = project_rows(pca, matrix, st.terms, st.maps.threads);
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
  out.parameters = bake_parameters(scene, st, nd);
  out.times.total_ms = ms_since(t_start);
  return out;
}

std::vector<BakeSection> bake_sections(const BakeOutputs& o, bool f16) {
  const ElementType storage = f16 ? ElementType::F16 : ElementType::F32;
  const float total = float(o.total_variance);
  return {make_float_section(kSectionMean, storage, o.mean, 1, o.texels),
          make_float_section(kSectionEigenvectors, storage, o.eigenvectors, o.terms, o.texels),
          make_float_section(kSectionEigenvalues, ElementType::F32, o.eigenvalues, 1, o.terms),
          make_float_section(kSectionCoefficients, storage, o.coefficients, o.vertices, o.terms),
          make_float_section(kSectionTotalVariance, ElementType::F32, std::span<const float>(&total, 1), 1, 1)};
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
  const BakeParameters expected = bake_parameters(scene, st, st.terms);
  BakeExpectation ex;
  ex.geometry_hash = geometry_hash(scene);
  // With max_residual, N_D is known only after the bake: compare everything else below.
  if (st.max_residual == 0.0) ex.parameters = expected;
  ex.sections = {{kSectionMean, ElementType::F32, 1, texels, true},
                 {kSectionEigenvectors, ElementType::F32, std::nullopt, texels, true},
                 {kSectionEigenvalues, ElementType::F32, 1, std::nullopt, false},
                 {kSectionCoefficients, ElementType::F32, vertices, std::nullopt, true},
                 {kSectionTotalVariance, ElementType::F32, 1, 1, false}};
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

BakeOutputs load_or_bake(const BakeCache& cache, const Scene& scene, vk::Context* context, const BakeSettings& settings,
                         const BakeProgressFn& progress, bool* hit) {
  if (std::optional<BakeOutputs> cached = cache.load(scene, settings)) {
    if (hit) *hit = true;
    return std::move(*cached);
  }
  if (hit) *hit = false;
  BakeOutputs out = run_bake(scene, context, settings, progress);
  cache.store(scene, settings, out);
  return out;
}

}  // namespace sgb::bake
