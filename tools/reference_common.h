#pragma once
// What the reference tools share: the tracer and cache inputs for a loaded scene, flags, progress.
#include <fmt/format.h>
#include <unistd.h>

#include <cstdio>
#include <memory>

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

}  // namespace sgb::tools
