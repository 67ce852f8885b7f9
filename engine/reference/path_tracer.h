#pragma once
// The reference path tracer: the project's ground truth (issue 4). CPU, Embree (rtcIntersect1 /
// rtcOccluded1) on all cores, double-precision shading with the exact glTF reference BRDF
// (brdf.h), the environment sampled from its texels (environment_light.h) and emissive triangles,
// combined with BRDF sampling by multiple importance sampling (power heuristic).
//
// What each mode counts, in reflections (surface vertices a path has before it reaches light;
// METHOD.md section 5):
//   direct    0 and 1: the background and emitters the camera sees, and light reflected once;
//   indirect  2 only: light reflected exactly twice (the paper's one bounce);
//   combined  0, 1 and 2: direct + indirect, what the renderer's final image approximates;
//   full      0 .. max_depth (Russian roulette from the third reflection on).
// Pixels are areas (METHOD.md section 5): by default sample s of a pixel goes through the
// scrambled (0,2)-sequence's point s over the pixel's square (core/pixel_samples.h: stratified at
// every power of two, a box filter). PixelFilter::PixelCentre sends every ray through the pixel
// centre instead, as the renderer's unantialiased G-buffer does: a check, never a truth.
//
// Determinism: sample s of pixel p draws from Rng(seed, p, s) and is accumulated in sample order
// by one thread, so an image is bit-identical for any thread count or pass split, and the
// snapshot at N samples of a longer render equals a render of N samples.
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "image/image.h"
#include "scene/camera.h"

namespace sgb {
struct Scene;
}

namespace sgb::reference {

enum class Mode { Direct, Indirect, Combined, Full };
enum class LightSampling { Mis, LightOnly, BrdfOnly };  // the single-technique modes are for tests
enum class PixelFilter { Box, PixelCentre };

const char* to_string(Mode mode);
const char* to_string(LightSampling sampling);
const char* to_string(PixelFilter filter);  // "box", "pixel-centre"
// Throws sgb::InputError listing the accepted names.
Mode parse_mode(const std::string& name);
LightSampling parse_light_sampling(const std::string& name);
PixelFilter parse_pixel_filter(const std::string& name);

struct RenderProgress {
  uint32_t spp = 0;         // samples per pixel done
  uint32_t target_spp = 0;  // 0 when only a time budget bounds the render
  double elapsed_s = 0.0;
  double eta_s = -1.0;      // < 0 unknown
};

struct ReferenceImage {
  ImageF radiance;  // RGB, the mean of the samples
  ImageF variance;  // RGB, the variance of that mean (sample variance / spp); 0 at 1 spp
  ImageF coverage;  // 1 channel: the share of the pixel's samples whose camera ray hits geometry (pixel centre: 0 or 1)
  uint32_t spp = 0;
  double time_ms = 0.0;      // tracing only (the Embree scene is built before)
  uint64_t rays = 0;         // rtcIntersect1 + rtcOccluded1 calls
  uint64_t invalid_samples = 0;  // non-finite sample values, replaced by 0 (should stay 0)
  double rays_per_second() const { return time_ms > 0.0 ? double(rays) / (time_ms * 1e-3) : 0.0; }
};

struct ReferenceSettings {
  uint32_t width = 256, height = 192;
  uint32_t spp = 64;            // 0: unbounded (needs a time budget)
  double time_budget_s = 0.0;   // > 0: stop at the end of the pass that would overrun it
  Mode mode = Mode::Combined;
  uint32_t max_depth = 8;       // full mode: most reflections per path (>= 1)
  uint64_t seed = 1;
  PixelFilter filter = PixelFilter::Box;
  bool background = true;       // the environment seen by the camera counts as direct light
  LightSampling sampling = LightSampling::Mis;
  uint32_t threads = 0;         // 0: all cores
  // Called (from the calling thread) whenever spp reaches one of these counts, with the image so far.
  std::vector<uint32_t> snapshots;
  std::function<void(const ReferenceImage&)> on_snapshot;
  std::function<void(const RenderProgress&)> on_progress;  // after every pass
};

class ReferenceTracer {
 public:
  // `scene` may be null (environment only). `environment` is the 3-channel map; rotation and
  // intensity as in the manifest. Builds the Embree scene (and copies what it needs).
  ReferenceTracer(const Scene* scene, const ImageF& environment, double env_rotation_deg, double env_intensity,
                  const Camera& camera);
  ~ReferenceTracer();
  ReferenceTracer(const ReferenceTracer&) = delete;
  ReferenceTracer& operator=(const ReferenceTracer&) = delete;

  // Throws sgb::InputError for settings that make no image (0 size, no spp and no budget, ...).
  ReferenceImage render(const ReferenceSettings& settings) const;

  uint32_t emissive_triangles() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The power heuristic (Veach 1997) for two techniques with one sample each.
inline double power_heuristic(double pdf_a, double pdf_b) {
  const double a = pdf_a * pdf_a, b = pdf_b * pdf_b;
  return a + b > 0.0 ? a / (a + b) : 0.0;
}

}  // namespace sgb::reference
