#pragma once
// The bake service (issue 5, item 6): the whole precompute of one scene (or one shard of its
// vertices) as one call, its bake file, and the cache that the renderer and `bake` share.
//
// run_bake() is a numbered recipe:
//   1. Maps: the R x R hemisphere distance maps of every vertex of the range into one host matrix
//      (vertices x texels, float32), in batches of vertices through DeviceMapBaker (a Vulkan
//      context) or bake_maps_embree (no context); progress after every batch.
//   2. PCA: pca_power_iteration over a MatrixRowSource of that matrix (host, double precision),
//      `terms` components, progress after every data pass.
//   3. Coefficients: project_rows, vertices x terms.
//   4. N_D: `terms`, or with max_residual > 0 the smallest N_D whose residual variance ratio is at
//      most max_residual (all `terms` if none reaches it); the outputs keep the first N_D.
//
// The bake file (bake/bake_file.h) holds the sections
//   "mean"            1 x T     float32 (or float16 with BakeSettings::store_f16)
//   "eigenvectors"    N_D x T   float32 (or float16)
//   "eigenvalues"     1 x N_D   float32 (always: variances can exceed float16's range)
//   "coefficients"    V x N_D   float32 (or float16)
//   "total-variance"  1 x 1     float32: trace of the covariance, for the residual ratio
// with T = R^2 texels (row j, column i of a map at j * R + i) and V the vertices of the range;
// a map is reconstructed as mean + sum_j coefficients[v][j] eigenvectors[j].
//
// The cache (BakeCache) names a file after the geometry hash and the parameters hash, so a moved
// vertex or another setting is a different file; the whole header is compared again on load, so
// a collision is a miss, never a wrong bake. The compute and Embree bakes trace the same rays and
// agree to the tolerance (tests/gpu/bake_maps_test.cpp), so which one made a bake is not
// part of the key: a bake from either serves both.
//
// Shards: --vertices A:B runs the whole pipeline (maps, PCA, coefficients) on vertices [A, B)
// and records the range in BakeParameters. Merging shards (one PCA over several shards' maps)
// is NOT implemented yet: a shard's file is usable on its own only for its range.
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "bake/bake_file.h"
#include "bake/cpu_bake.h"
#include "scene/scene.h"

namespace sgb::vk {
class Context;
}

namespace sgb::bake {

// Bumped whenever the service changes what a bake contains for the same settings.
inline constexpr uint32_t kBakeServiceVersion = 1;

// A hash of what the maps see: positions, normals and triangles (not materials: they do not change
// a distance).
uint64_t geometry_hash(const Scene& scene);

struct BakeSettings {
  MapBakeSettings maps;              // resolution, distance scale and normal offset (0: the scene's defaults)
  uint32_t terms = 48;               // N_D, or the most N_D may be with max_residual
  double max_residual = 0.0;         // > 0: the smallest N_D with residual variance ratio <= this
  bool use_device = true;            // with a context: the compute bake; without one Embree is used regardless
  uint32_t vertex_begin = 0;         // the shard [vertex_begin, vertex_end); vertex_end 0: to the last vertex
  uint32_t vertex_end = 0;
  uint32_t pca_oversampling = 16;    // block of terms + oversampling vectors
  uint32_t pca_max_iterations = 100;
  uint32_t pca_seed = 1;
  uint32_t batch_vertices = 512;     // vertices per map batch (the progress granularity)
  uint64_t max_device_batch_bytes = uint64_t(64) << 20;  // device buffer of one bake-maps dispatch batch
  bool store_f16 = false;            // mean, eigenvectors and coefficients as float16 in the file
  bool maps_f16 = true;              // hold the raw maps as float16 on the host while the PCA runs: half
                                     // the peak memory (1.2 GiB instead of 2.4 at paper size); the values
                                     // are in [0, 1], so the rounding (<= 2^-11 relative) is far below
                                     // the PCA's own error
};

// The settings with every default resolved against the scene (distance scale, normal offset,
// vertex_end); throws sgb::InputError naming the field for a range outside the scene, a resolution
// of 0, terms of 0 or more than the texels, or a max_residual outside [0, 1).
BakeSettings resolve_settings(const Scene& scene, const BakeSettings& settings);

// Hash of every resolved setting that changes the result (not use_device, threads, packets,
// batch sizes: they do not change the bake).
uint64_t parameters_hash(const BakeSettings& resolved);

// The BakeParameters block of a bake with these resolved settings and N_D = pca_terms.
BakeParameters bake_parameters(const Scene& scene, const BakeSettings& resolved, uint32_t pca_terms);

enum class BakeStage : uint32_t { Maps, Pca, Coefficients };
const char* to_string(BakeStage stage);

struct BakeProgress {
  BakeStage stage = BakeStage::Maps;
  uint64_t done = 0;        // Maps: vertices; Pca: data passes (mean pass included); Coefficients: 0 or 1
  uint64_t total = 0;       // Maps: vertices; Pca: the most passes (max_iterations + 1); Coefficients: 1
  double stage_ms = 0.0;    // time in this stage so far
};
using BakeProgressFn = std::function<void(const BakeProgress&)>;

struct BakeTimes {
  double maps_ms = 0.0;
  double pca_ms = 0.0;
  double coefficients_ms = 0.0;
  double total_ms = 0.0;
};

struct BakeOutputs {
  uint64_t geometry_hash = 0;
  BakeParameters parameters;          // as written to the file (pca_terms = N_D)
  uint32_t vertices = 0;              // V: the range's vertex count
  uint32_t texels = 0;                // T = R^2
  uint32_t terms = 0;                 // N_D
  std::vector<float> mean;            // T
  std::vector<float> eigenvectors;    // N_D x T, row-major
  std::vector<float> eigenvalues;     // N_D, descending
  std::vector<float> coefficients;    // V x N_D, row-major
  double total_variance = 0.0;        // trace of the maps' covariance
  double explained_variance = 0.0;    // sum of the N_D eigenvalues / total_variance (1 when total is 0)
  double residual_ratio = 0.0;        // 1 - explained_variance
  // Run statistics (zero when loaded from the cache).
  BakeTimes times;
  uint64_t maps_peak_bytes = 0;       // the host maps matrix
  uint64_t rays = 0;
  uint32_t pca_iterations = 0;
  bool pca_converged = false;
  bool device_bake = false;           // the maps came from the compute bake
  bool from_cache = false;
};

// Stages 1-4 above. `context` null: the Embree bake (as use_device = false). Throws
// sgb::InputError for bad settings (resolve_settings), sgb::Error for a failed bake.
BakeOutputs run_bake(const Scene& scene, vk::Context* context, const BakeSettings& settings,
                     const BakeProgressFn& progress = {});

// The sections of a bake file (listed at the top) and their sizes.
std::vector<BakeSection> bake_sections(const BakeOutputs& outputs, bool store_f16);
// Writes the bake atomically to `path` (write_bake_file).
void write_bake(const std::string& path, const BakeOutputs& outputs, bool store_f16 = false);
// Reads a bake written by write_bake, checking it against the scene and the settings; throws
// BakeFileError (read_bake_file's kinds; a shape that does not match N_D is SectionMismatch).
BakeOutputs read_bake(const std::string& path, const Scene& scene, const BakeSettings& settings);

// $SGB_CACHE_DIR/bake, else $XDG_CACHE_HOME/sgbounce/bake, else $HOME/.cache/sgbounce/bake.
std::string default_bake_cache_dir();

class BakeCache {
 public:
  explicit BakeCache(std::string dir = default_bake_cache_dir());
  const std::string& dir() const { return dir_; }
  // "<geometry hash>-<parameters hash>.sgbbake" in dir().
  std::string path_for(const Scene& scene, const BakeSettings& settings) const;
  // The bake when the cache holds a good one for this scene and these settings, else nullopt:
  // silently for a missing file or another scene or setting, with a log_warning for a corrupt,
  // truncated or mismatched one (the caller bakes again and store() replaces it). An unreadable
  // entry (a folder, no permission, an I/O error) is rethrown: a re-bake cannot fix it.
  std::optional<BakeOutputs> load(const Scene& scene, const BakeSettings& settings) const;
  // Creates the folder, removes stale temporary files, writes atomically; returns the path.
  std::string store(const Scene& scene, const BakeSettings& settings, const BakeOutputs& outputs) const;
  // Removes "*.tmp-*" files older than `min_age_s` that killed writers left behind; returns how many.
  uint32_t remove_stale_temporaries(double min_age_s = 300.0) const;

 private:
  std::string dir_;
};

// load(), else run_bake() and store(). `hit` says which happened.
BakeOutputs load_or_bake(const BakeCache& cache, const Scene& scene, vk::Context* context, const BakeSettings& settings,
                         const BakeProgressFn& progress = {}, bool* hit = nullptr);

}  // namespace sgb::bake
