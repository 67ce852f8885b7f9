#pragma once
// Reference images on disk, and the cache of converged references.
//
// A reference EXR holds R, G, B (the estimate), variance.R/G/B (the per-pixel variance of that
// estimate), coverage (1 where the centre ray hits geometry), and the header attributes
//   sgbounce:reference:spp, :time_ms, :rays, :rays_per_second, :mode, :seed, :sampling,
//   :max_depth, :filter, :key (the cache key below), plus whatever the caller adds.
//
// The cache holds renders with a fixed sample count, keyed by everything that changes the image:
// a hash of the scene's geometry and materials, of the environment texels, its rotation and
// intensity, the camera, the size, mode, depth, sampling, seed, pixel filter and spp, and the tracer's
// version: kTracerVersion and a hash of the tracer's sources made by the build, so that editing
// the tracer makes every cached reference stale without anyone remembering to bump a number
// (a stale truth from a buggy BRDF once failed a convergence test here). The file is named after
// the key's hash; the whole key is stored inside and compared on load, so a collision or a stale
// file is a miss, never a wrong image. Unreadable, truncated or mismatched files are reported
// (one warning) and rendered again; writes are atomic (write_exr), so a killed render leaves no
// entry.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "image/image.h"
#include "reference/path_tracer.h"

namespace sgb {
struct Scene;
}

namespace sgb::reference {

constexpr int kTracerVersion = 2;  // 2: stratified box filter by default, the filter in the key

void write_reference_exr(const std::string& path, const ReferenceImage& image, const ReferenceSettings& settings,
                         const std::string& key, std::vector<ImageAttribute> extra = {});

struct LoadedReference {
  ReferenceImage image;
  std::string key;  // empty when the file has none
  std::vector<ImageAttribute> metadata;
};
// Throws sgb::InputError for a file that is not a reference EXR (missing channels or attributes).
LoadedReference read_reference_exr(const std::string& path);

uint64_t hash_scene(const Scene& scene);
uint64_t hash_image(const ImageF& image);

struct CacheInputs {
  const Scene* scene = nullptr;
  const ImageF* environment = nullptr;
  double env_rotation_deg = 0.0;
  double env_intensity = 1.0;
  Camera camera;
};
// The cache key (a one-line JSON object). Time-budgeted settings have no key (they are not cached).
std::string cache_key(const CacheInputs& inputs, const ReferenceSettings& settings);

// $SGB_CACHE_DIR/reference, else $XDG_CACHE_HOME/sgbounce/reference, else
// $HOME/.cache/sgbounce/reference.
std::string default_cache_dir();

class ReferenceCache {
 public:
  explicit ReferenceCache(std::string dir) : dir_(std::move(dir)) {}
  const std::string& dir() const { return dir_; }
  std::string path_for(const std::string& key, const std::string& label) const;
  // A hit only when the file reads back whole and holds this exact key.
  std::optional<ReferenceImage> load(const std::string& key, const std::string& label) const;
  // Creates the folder if needed. Failure to store is a warning, not an error (the image exists).
  void store(const std::string& key, const std::string& label, const ReferenceImage& image,
             const ReferenceSettings& settings) const;

 private:
  std::string dir_;
};

// Loads the reference from `cache` when it holds it, else renders and stores it. `label` names
// the file (e.g. the scene's name); `hit` says which happened; `key_out` receives cache_key()
// (computed once, with or without a cache: hashing the scene and environment is not free).
ReferenceImage render_cached(const ReferenceTracer& tracer, const CacheInputs& inputs,
                             const ReferenceSettings& settings, const ReferenceCache* cache,
                             const std::string& label, bool* hit = nullptr, std::string* key_out = nullptr);

}  // namespace sgb::reference
