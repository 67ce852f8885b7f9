#include "tool_common.h"

#include <fmt/format.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "core/error.h"
#include "image/environment_map.h"

namespace sgb::tools {

void add_device_flags(CLI::App& app, DeviceFlags& flags) {
  app.add_option("--device", flags.device,
                 "Vulkan device: auto (a GPU if present, else lavapipe), gpu, cpu, or a substring of the device name; "
                 "the SGB_DEVICE environment variable overrides it")
      ->capture_default_str();
  app.add_flag("--validation", flags.validation, "enable the Vulkan validation layer (any message is reported)");
}

vk::ContextOptions context_options(const DeviceFlags& f) {
  vk::ContextOptions o;
  if (f.device == "auto") o.device = vk::DevicePreference::Auto;
  else if (f.device == "gpu") o.device = vk::DevicePreference::Gpu;
  else if (f.device == "cpu") o.device = vk::DevicePreference::Cpu;
  else o.device_name = f.device;
  // On in debug builds (ContextOptions' default) and whenever --validation is given.
  o.validation = o.validation || f.validation;
  return o;
}

int run(CLI::App& app, int argc, char** argv, const std::function<int()>& body) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    std::fputs(app.help().c_str(), stdout);
    return 0;
  } catch (const CLI::CallForAllHelp&) {
    std::fputs(app.help("", CLI::AppFormatMode::All).c_str(), stdout);
    return 0;
  } catch (const CLI::CallForVersion&) {
    std::printf("%s %s\n", app.get_name().c_str(), SGB_VERSION);
    return 0;
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "%s: error: %s\n\n%s", app.get_name().c_str(), e.what(), app.help().c_str());
    return 2;
  }
  try {
    return body();
  } catch (const InputError& e) {
    std::fprintf(stderr, "%s: error: %s\n", app.get_name().c_str(), e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: error: %s\n", app.get_name().c_str(), e.what());
    return 1;
  }
}

LoadedScene load_scene_and_environment(const std::string& scene_path, uint32_t width, uint32_t height,
                                       const std::string& environment) {
  LoadedScene s;
  s.manifest = load_scene(scene_path);
  if (!environment.empty()) s.manifest.environment_path = environment;
  if (width) s.manifest.width = width;
  if (height) s.manifest.height = height;
  if (!s.manifest.gltf_path.empty()) s.scene = load_gltf(s.manifest.gltf_path);
  s.camera = resolve_camera(s.manifest, s.scene ? &*s.scene : nullptr);
  s.environment = load_environment_map(s.manifest.environment_path);
  return s;
}

FrameSettings frame_settings(const LoadedScene& loaded) {
  const SceneManifest& m = loaded.manifest;
  FrameSettings f;
  f.width = m.width;
  f.height = m.height;
  f.camera = loaded.camera;
  f.env_rotation_deg = m.env_rotation_deg;
  f.env_intensity = m.env_intensity;
  f.exposure_ev = m.exposure_ev;
  return f;
}

void write_file_atomically(const std::string& path, const void* data, size_t bytes, const std::string& what) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp, std::ios::binary);
    if (!f) throw Error(fmt::format("{} {}: cannot open {} for writing (does the folder exist?)", what, path, tmp));
    f.write(static_cast<const char*>(data), std::streamsize(bytes));
    f.close();
    if (!f) {
      std::error_code ignored;
      std::filesystem::remove(tmp, ignored);
      throw Error(fmt::format("{} {}: writing {} failed (disk full or no permission?)", what, path, tmp));
    }
  }
  std::filesystem::rename(tmp, path);
}

}  // namespace sgb::tools
