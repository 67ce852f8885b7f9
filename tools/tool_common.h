#pragma once
// What the tools share: device flags, the error-to-exit-code policy, scene loading.
#include <CLI/CLI.hpp>

#include <algorithm>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "frame/frame.h"
#include "scene/manifest.h"
#include "scene/scene.h"
#include "vk/context.h"

namespace sgb::tools {

struct DeviceFlags {
  std::string device = "auto";  // auto|gpu|cpu|<name substring>
  bool validation = false;
};

// Adds --device and --validation.
void add_device_flags(CLI::App& app, DeviceFlags& flags);
vk::ContextOptions context_options(const DeviceFlags& flags);

// Parses, then runs `body`. Exit codes: 0 success; 2 bad flags or values (message and usage on
// stderr) or bad input files; 1 any other failure (message on stderr). Library errors are printed
// here and only here.
int run(CLI::App& app, int argc, char** argv, const std::function<int()>& body);

// Loads the manifest, its glTF scene (if it names one) and environment map, resolves the camera,
// and applies the --width/--height overrides (0 = manifest) and --environment (empty = manifest's map;
// the rotation and intensity stay the manifest's).
struct LoadedScene {
  SceneManifest manifest;
  std::optional<Scene> scene;
  Camera camera;
  EnvironmentMap environment;
};
LoadedScene load_scene_and_environment(const std::string& scene_path, uint32_t width, uint32_t height,
                                       const std::string& environment = {});
// The median (the mean of the middle two for an even count); 0 for none.
inline double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// Adds --environment (an .hdr or .exr map that replaces the manifest's).
inline void add_environment_flag(CLI::App& app, std::string& environment) {
  app.add_option("--environment,--env", environment, "environment map (.hdr, .exr) instead of the manifest's");
}

FrameSettings frame_settings(const LoadedScene& loaded);

// Writes `bytes` to a temporary name beside `path`, then renames it over `path`: a reader never
// sees half a file. Throws sgb::Error naming `what` (the option, say) when writing fails.
void write_file_atomically(const std::string& path, const void* data, size_t bytes, const std::string& what);

}  // namespace sgb::tools
