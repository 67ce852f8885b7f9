#pragma once
// What the reference tools share: the tracer and cache inputs for a loaded scene, flags, progress.
#include <fmt/format.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <vector>

#include "image/metrics.h"
#include "reference/path_tracer.h"
#include "reference/reference_io.h"
#include "tool_common.h"

namespace sgb::tools {

inline reference::CacheInputs cache_inputs(const LoadedScene& loaded) {
  reference::CacheInputs in;
  in.scene = loaded.scene ? &*loaded.scene : nullptr;
  in.environment = &loaded.environment.radiance;
  in.env_rotation_deg = loaded.manifest.env_rotation_deg;
  in.env_intensity = loaded.manifest.env_intensity;
  in.camera = loaded.camera;
  return in;
}

inline std::unique_ptr<reference::ReferenceTracer> make_tracer(const LoadedScene& loaded) {
  return std::make_unique<reference::ReferenceTracer>(loaded.scene ? &*loaded.scene : nullptr,
                                                      loaded.environment.radiance, loaded.manifest.env_rotation_deg,
                                                      loaded.manifest.env_intensity, loaded.camera);
}

// A one-line progress report with ETA, redrawn in place, only when stderr is a terminal.
inline std::function<void(const reference::RenderProgress&)> terminal_progress(std::string what) {
  if (!isatty(fileno(stderr))) return {};
  return [what](const reference::RenderProgress& p) {
    std::string line = fmt::format("{}: {} spp", what, p.spp);
    if (p.target_spp) line += fmt::format(" of {}", p.target_spp);
    line += fmt::format(", {:.1f} s", p.elapsed_s);
    if (p.eta_s >= 0.0) line += fmt::format(", ETA {:.1f} s", p.eta_s);
    std::fprintf(stderr, "\r%-72s", line.c_str());
    if (p.target_spp && p.spp >= p.target_spp) std::fputc('\n', stderr);
    std::fflush(stderr);
  };
}

// The first three channels of a frame's radiance (RGBA), as the reference's truth holds them.
inline ImageF rgb_of(const ImageF& rgba) {
  ImageF out(rgba.width, rgba.height, 3);
  for (size_t i = 0; i < size_t(rgba.width) * rgba.height; ++i)
    for (uint32_t c = 0; c < 3; ++c) out.texels[i * 3 + c] = rgba.texels[i * rgba.channels + c];
  return out;
}

// The relMSE that a truth's own noise adds to every measurement against it: its per-texel variance
// of the mean over the squared value (the relMSE's denominator), averaged.
inline double truth_relmse_noise(const reference::ReferenceImage& truth) {
  double noise = 0.0;
  for (size_t i = 0; i < truth.variance.texels.size(); ++i) {
    const double y = truth.radiance.texels[i];
    noise += truth.variance.texels[i] / (y * y + kRelMseEpsilon);
  }
  return truth.variance.texels.empty() ? 0.0 : noise / double(truth.variance.texels.size());
}

// A time-vs-error curve (points with time_ms and rel_mse, in the order of growing time), read in
// log-log: the error at time t (clamped to the curve's ends), and the time at which it first reaches
// relMSE e (< 0 if never).
template <class Point>
double error_at_time(const std::vector<Point>& c, double t) {
  if (t <= c.front().time_ms) return c.front().rel_mse;
  for (size_t i = 1; i < c.size(); ++i)
    if (t <= c[i].time_ms) {
      const double a = std::log(c[i - 1].time_ms), b = std::log(c[i].time_ms);
      const double w = (std::log(t) - a) / (b - a);
      return std::exp((1 - w) * std::log(c[i - 1].rel_mse) + w * std::log(c[i].rel_mse));
    }
  return c.back().rel_mse;
}

template <class Point>
double time_for_error(const std::vector<Point>& c, double e) {
  if (c.front().rel_mse <= e) return c.front().time_ms;
  for (size_t i = 1; i < c.size(); ++i)
    if (c[i].rel_mse <= e) {
      const double a = std::log(c[i - 1].rel_mse), b = std::log(c[i].rel_mse);
      const double w = (std::log(e) - a) / (b - a);
      return std::exp((1 - w) * std::log(c[i - 1].time_ms) + w * std::log(c[i].time_ms));
    }
  return -1.0;
}

}  // namespace sgb::tools
