#pragma once
// The bake service (issue 5, item 6): the whole precompute of one scene (or one shard of its
// vertices) as one call, its bake file, and the cache that the renderer and `bake` share.
//
// run_bake() is a numbered recipe for the whole scene:
//   1. Maps: the R x R hemisphere distance maps of every vertex into one host matrix (vertices x
//      texels, float16: 1.2 GiB at paper size instead of 2.4), in batches of vertices through
//      DeviceMapBaker (a Vulkan context) or bake_maps_embree (no context); each batch's
//      visibility (the SSDF, bake/visibility.h) at R_v x R_v right after it, from the float maps:
//      in the same graph on the device ("bake-visibility", R_v <= 64), else on the host.
//      Vertex ranges that the cache holds as shards (below) are read instead of traced; with
//      checkpoint_vertices, the traced vertices are stored as checkpoint shards as they are
//      done, so a killed bake resumes where it stopped.
//   2. PCA: block power iteration over the maps (bake/pca.h on the host or bake/device_pca.h on
//      the device, both double precision: BakeSettings::pca), `terms` components, progress
//      after every data pass.
//   3. Coefficients: project_rows or device_project_rows, vertices x terms.
//   4. N_D: `terms`, or with max_residual > 0 the smallest N_D whose residual variance ratio is at
//      most max_residual (all `terms` if none reaches it); the outputs keep the first N_D.
//   5. Visibility: PCA of the SSDF maps (visibility_terms components) and their coefficients.
//   6. Statistics: the reconstruction error of the distances on a sample of vertices (at most
//      kStatisticsVertices, evenly spaced): mean, median and 99th-percentile relative distance
//      error over texels that hit, the share within 10%, and the share of texels whose hit/miss
//      class flips; for the
//      visibility, the share of texels whose sign (visible / occluded) flips.
//
// The bake file (bake/bake_file.h) holds the sections
//   "mean"                       1 x T     float32 (or float16 with BakeSettings::store_f16)
//   "eigenvectors"               N_D x T   float32 (or float16)
//   "eigenvalues"                1 x N_D   float32 (always: variances can exceed float16's range)
//   "coefficients"               V x N_D   float32 (or float16)
//   "total-variance"             1 x 1     float32: trace of the covariance, for the residual ratio
//   "vis-mean"                   1 x T_v   float32 (or float16): radians
//   "vis-eigenvectors"           N_V x T_v float32 (or float16)
//   "vis-eigenvalues"            1 x N_V   float32
//   "vis-coefficients"           V x N_V   float32 (or float16)
//   "vis-total-variance"         1 x 1     float32
//   "statistics"                 1 x 8     float32: sampled vertices, mean, median and p99 relative
//                                          distance error, share within 10%, distance class flips,
//                                          visibility sign flips, class flips by visibility
// with T = R^2 texels (row j, column i of a map at j * R + i), T_v = R_v^2 and V the scene's
// vertices; a map is reconstructed as mean + sum_j coefficients[v][j] eigenvectors[j].
//
// The cache (BakeCache) names a file after the geometry hash and the parameters hash, so a moved
// vertex or another setting is a different file; the whole header is compared again on load, so
// a collision is a miss, never a wrong bake. The compute and Embree bakes trace the same rays and
// agree to the tolerance (tests/gpu/bake_maps_test.cpp), so which one made a bake is not
// part of the key: a bake from either serves both.
//
// Shards (a farm's unit of work): run_shard() traces the maps and the visibility of the vertices
// [vertex_begin, vertex_end) and nothing else; BakeCache::store_shard() keeps them as
// "<geometry>-<maps hash>-<begin>-<end>.sgbshard" (sections "maps", V x T float16, and
// "visibility", V x T_v float32). The PCA needs every vertex, so it runs once, in run_bake(),
// over the shards found in the cache plus whatever they do not cover: merging is baking with
// the shards present. A shard's key (maps_hash) holds only what changes the maps (resolution,
// scale, offset, R_v), so shards serve every N_D. A corrupt shard is warned about and traced again.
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
// 3: origins moved into their faces (bake_origins); 4: the Embree bake counts hits in the open
// interval (t_min, t_max), no longer at t = 0 (EmbreeScene, embree_segment).
inline constexpr uint32_t kBakeServiceVersion = 4;

// Vertices sampled for the reconstruction statistics (step 6).
inline constexpr uint32_t kStatisticsVertices = 1024;

// A hash of what the maps see: positions, normals and triangles (not materials: they do not change
// a distance).
uint64_t geometry_hash(const Scene& scene);

// Where a stage after the maps runs.
// The PCA: Auto runs it on the device when the compute bake runs on a GPU; on the host when there
// is no context, the device is a CPU (lavapipe, where the host's blocked double kernels are 4-6x
// faster: NOTES.md, issue 5) or the block (terms + oversampling) exceeds the device's 64 vectors.
// Device: on the device (the oversampling is cut to fit 64 vectors; more than 64 terms is an
// InputError). Host and device give the same result to rounding (tests/gpu).
// The SSDF (visibility): Auto runs it on the device, in the maps' graph, when the compute bake runs
// on a GPU and R_v fits the pass's shared memory; on the host otherwise (on lavapipe the host's
// boundary-texel SSDF is ~16x faster than the pass, which reads shared memory lane by lane).
// Device: in the maps' graph (R_v above SGB_BAKE_VISIBILITY_MAX_RESOLUTION, or no compute bake, is
// an InputError). Both give the same values bit for bit (tests/gpu).
enum class Placement : uint32_t { Auto, Host, Device };
const char* to_string(Placement placement);

struct BakeSettings {
  MapBakeSettings maps;              // resolution, distance scale and normal offset (0: the scene's defaults)
  uint32_t terms = 48;               // N_D, or the most N_D may be with max_residual
  double max_residual = 0.0;         // > 0: the smallest N_D with residual variance ratio <= this
  uint32_t visibility_resolution = 0;  // R_v, dividing R; 0: min(32, R)
  uint32_t visibility_terms = 0;       // N_V; 0: min(32, R_v^2)
  bool use_device = true;            // with a context: the compute bake; without one Embree is used regardless
  Placement pca = Placement::Auto;   // where the PCAs (distances, visibility) and coefficients run
  Placement ssdf = Placement::Auto;  // where the SSDF of the traced maps is computed
  uint32_t vertex_begin = 0;         // run_shard's range [vertex_begin, vertex_end); vertex_end 0: to the last
  uint32_t vertex_end = 0;           // vertex. run_bake always bakes every vertex and refuses a partial range
  uint32_t checkpoint_vertices = 0;  // > 0 (run_bake with a cache): store traced maps as checkpoint shards
                                     // of this many vertices, removed once the bake is stored
  uint32_t pca_oversampling = 16;    // block of terms + oversampling vectors
  uint32_t pca_max_iterations = 100;
  uint32_t pca_seed = 1;
  uint32_t batch_vertices = 512;     // vertices per map batch (the progress granularity)
  uint64_t max_device_batch_bytes = uint64_t(64) << 20;  // device buffer of one bake-maps dispatch batch
  bool store_f16 = false;            // mean, eigenvectors and coefficients as float16 in the file
};

// The settings with every default resolved against the scene (distance scale, normal offset,
// vertex_end); throws sgb::InputError naming the field for a range outside the scene, a resolution
// of 0, terms of 0 or more than the texels, or a max_residual outside [0, 1).
BakeSettings resolve_settings(const Scene& scene, const BakeSettings& settings);

// Hash of every resolved setting that changes the result (not use_device, threads, packets,
// batch sizes, checkpoints: they do not change the bake).
uint64_t parameters_hash(const BakeSettings& resolved);
// Hash of the settings that change the maps and the visibility maps (a shard's key): resolution,
// distance scale, normal offset, R_v, and the versions; not the range, N_D or the PCA's settings.
uint64_t maps_hash(const BakeSettings& resolved);

// The BakeParameters block of a bake with these resolved settings and N_D = pca_terms.
BakeParameters bake_parameters(const Scene& scene, const BakeSettings& resolved, uint32_t pca_terms);

enum class BakeStage : uint32_t { Maps, Pca, Coefficients, Visibility };
const char* to_string(BakeStage stage);

struct BakeProgress {
  BakeStage stage = BakeStage::Maps;
  uint64_t done = 0;        // Maps: vertices (traced or read from shards); Pca: data passes (mean pass
                            // included); Coefficients and Visibility: 0 or 1
  uint64_t total = 0;       // Maps: vertices; Pca: the most passes (max_iterations + 1); else 1
  double stage_ms = 0.0;    // time in this stage so far
};
using BakeProgressFn = std::function<void(const BakeProgress&)>;

struct BakeTimes {
  double maps_ms = 0.0;             // tracing, SSDF and reading shards
  double ssdf_ms = 0.0;             // of maps_ms: the SSDF of traced vertices
  double pca_ms = 0.0;
  double coefficients_ms = 0.0;
  double visibility_ms = 0.0;       // the visibility PCA and its coefficients
  double statistics_ms = 0.0;
  double total_ms = 0.0;
};

// The visibility part of a bake: the SSDF maps (R_v x R_v angles in radians, + visible) in PCA form.
struct VisibilityBake {
  uint32_t resolution = 0;            // R_v
  uint32_t texels = 0;                // T_v = R_v^2
  uint32_t terms = 0;                 // N_V
  std::vector<float> mean;            // T_v
  std::vector<float> eigenvectors;    // N_V x T_v
  std::vector<float> eigenvalues;     // N_V
  std::vector<float> coefficients;    // V x N_V
  double total_variance = 0.0;
  double explained_variance = 0.0;
};

// Step 6, on a sample of vertices: how well the stored PCA reproduces the traced maps.
struct BakeStatistics {
  uint32_t sampled_vertices = 0;
  double mean_relative_error = 0.0;   // |d' - d| / max(d, 0.01 s) over texels that hit in both
  double median_relative_error = 0.0;
  double p99_relative_error = 0.0;
  double within_10_percent = 0.0;     // share of those texels with a relative error <= 0.1
  double class_flips = 0.0;           // share of texels: hit <-> miss
  double class_flips_by_visibility = 0.0;  // the same when hit/miss comes from the visibility's sign
                                           // (the coarse SSDF texel over the map texel) instead
  double visibility_sign_flips = 0.0; // share of SSDF texels whose sign flips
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
  VisibilityBake visibility;
  BakeStatistics statistics;
  // Run statistics (zero when loaded from the cache).
  BakeTimes times;
  uint64_t maps_peak_bytes = 0;       // the host maps matrix
  uint64_t device_peak_bytes = 0;     // device memory reserved at most by one stage (maps or a PCA)
  uint64_t rays = 0;
  uint32_t pca_iterations = 0;
  bool pca_converged = false;
  bool device_bake = false;           // the traced maps came from the compute bake
  bool device_pca = false;            // the PCAs ran on the device
  bool device_ssdf = false;           // the traced maps' SSDF ran on the device
  bool from_cache = false;
  uint32_t shard_vertices = 0;        // vertices read from shards in the cache instead of traced
  uint32_t shards_used = 0;
};

// The maps and visibility maps of one vertex range: run_shard's product, a bake file of its own.
struct MapShard {
  uint64_t geometry_hash = 0;
  BakeParameters parameters;          // the range; pca_terms 0; parameters_hash = maps_hash
  uint32_t texels = 0, visibility_texels = 0;
  std::vector<uint16_t> maps;         // (end - begin) x T, float16
  std::vector<float> visibility;      // (end - begin) x T_v
  uint64_t rays = 0;
  double maps_ms = 0.0, ssdf_ms = 0.0;
  bool device_bake = false;
  bool device_ssdf = false;
  uint32_t vertex_count() const { return parameters.vertex_end - parameters.vertex_begin; }
};

class BakeCache;

// Steps 1-6 above for every vertex of the scene. `context` null: the Embree bake (as use_device =
// false). `shards` non-null: ranges held there as shards are read instead of traced, and with
// checkpoint_vertices the traced ranges are stored there. Throws sgb::InputError for bad settings
// (resolve_settings) or a partial vertex range (that is a shard: run_shard), sgb::Error for a
// failed bake.
BakeOutputs run_bake(const Scene& scene, vk::Context* context, const BakeSettings& settings,
                     const BakeProgressFn& progress = {}, const BakeCache* shards = nullptr);

// Step 1 alone for the settings' vertex range.
MapShard run_shard(const Scene& scene, vk::Context* context, const BakeSettings& settings,
                   const BakeProgressFn& progress = {});
void write_shard(const std::string& path, const MapShard& shard);
// Throws BakeFileError as read_bake; `settings` must name the shard's range.
MapShard read_shard(const std::string& path, const Scene& scene, const BakeSettings& settings);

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
  // "<geometry hash>-<maps hash>-<begin>-<end>.sgbshard" (checkpoint: ".ckpt.sgbshard") for the settings' range.
  std::string shard_path_for(const Scene& scene, const BakeSettings& settings, bool checkpoint = false) const;
  std::optional<MapShard> load_shard(const Scene& scene, const BakeSettings& settings) const;  // as load()
  std::string store_shard(const Scene& scene, const BakeSettings& settings, const MapShard& shard,
                          bool checkpoint = false) const;
  // The shard files for this scene and these maps settings, any range, sorted by range (names only:
  // they are validated when read).
  struct ShardEntry {
    std::string path;
    uint32_t vertex_begin = 0, vertex_end = 0;
    bool checkpoint = false;
  };
  std::vector<ShardEntry> list_shards(const Scene& scene, const BakeSettings& settings) const;
  // Removes the checkpoint shards of these maps settings (once their bake is stored); returns how many.
  uint32_t remove_checkpoints(const Scene& scene, const BakeSettings& settings) const;
  // Removes "*.tmp-*" files older than `min_age_s` that killed writers left behind; returns how many.
  uint32_t remove_stale_temporaries(double min_age_s = 300.0) const;

 private:
  std::string dir_;
};

// load(), else run_bake() (with the cache's shards) and store(); then removes the checkpoint
// shards of this bake. `hit` says which happened.
BakeOutputs load_or_bake(const BakeCache& cache, const Scene& scene, vk::Context* context, const BakeSettings& settings,
                         const BakeProgressFn& progress = {}, bool* hit = nullptr);

}  // namespace sgb::bake
