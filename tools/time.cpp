// time: the timing harness. Warm-up frames first (lavapipe compiles each pipeline at its first
// dispatch), then N frames; per pass the median, minimum and maximum GPU and CPU times and the
// frame rate, as a table and optionally as JSON.
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "direct_setup.h"
#include "tool_common.h"

using namespace sgb;

namespace {

struct Stats {
  double median = 0, min = 0, max = 0;
};

Stats stats_of(std::vector<double> v) {
  Stats s;
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  size_t n = v.size();
  s.median = n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
  s.min = v.front();
  s.max = v.back();
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"sgbounce timing harness: per-pass GPU and CPU times of the frame", "time"};
  std::string scene = SGB_DEFAULT_SCENE;
  std::string environment;
  std::string json_path;
  uint32_t frames = 20, warmup = 3, width = 0, height = 0;
  tools::DeviceFlags device;
  app.add_option("--scene,-s,scene", scene, "scene manifest (.json) or environment map (.hdr, .exr)")->capture_default_str();
  app.add_option("--frames,-n", frames, "frames to time after the warm-up")->check(CLI::Range(1u, 100000u))->capture_default_str();
  app.add_option("--warmup", warmup, "untimed frames first")->check(CLI::Range(0u, 1000u))->capture_default_str();
  app.add_option("--width,-W", width, "image width (default: the manifest's)")->check(CLI::Range(1u, kMaxImageSide));
  app.add_option("--height,-H", height, "image height (default: the manifest's)")->check(CLI::Range(1u, kMaxImageSide));
  app.add_option("--json", json_path, "also write the results as JSON to this file");
  tools::add_environment_flag(app, environment);
  tools::DirectFlags direct_flags;
  tools::add_direct_flags(app, direct_flags);
  tools::add_device_flags(app, device);

  return tools::run(app, argc, argv, [&]() -> int {
    tools::LoadedScene loaded = tools::load_scene_and_environment(scene, width, height, environment);
    tools::DirectSetup setup = tools::check_direct(direct_flags, loaded, scene);
    vk::Context context(tools::context_options(device));
    FrameRenderer renderer(context);
    renderer.set_environment(loaded.environment);
    if (loaded.scene) renderer.set_scene(*loaded.scene);
    tools::prepare_direct(setup, direct_flags, loaded, context, renderer);
    FrameSettings settings = tools::frame_settings(loaded);
    tools::apply_direct(setup, direct_flags, settings);
    // What a frame of the batch renderer does: render and read the radiance back.
    settings.read_radiance = true;

    for (uint32_t i = 0; i < warmup; ++i) renderer.render(settings);

    std::vector<std::string> order;
    std::map<std::string, std::vector<double>> gpu, cpu;
    std::vector<double> frame_gpu, frame_wall;
    graph::ExecutionReport last;
    for (uint32_t i = 0; i < frames; ++i) {
      auto t0 = std::chrono::steady_clock::now();
      FrameResult r = renderer.render(settings);
      frame_wall.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      frame_gpu.push_back(r.report.gpu_total_ms);
      for (const graph::PassTiming& t : r.report.passes) {
        if (!gpu.count(t.name)) order.push_back(t.name);
        gpu[t.name].push_back(t.gpu_ms);
        cpu[t.name].push_back(t.cpu_ms);
      }
      last = std::move(r.report);
    }

    fmt::print("time: scene '{}' {}x{} on {} ({}), {} warm-up + {} timed frames, mode {}\n", loaded.manifest.name,
               settings.width, settings.height, context.device_info().name, vk::to_string(context.device_info().type), warmup,
               frames, mode_summary(setup, direct_flags));
    fmt::print("{:<24} {:>10} {:>10} {:>10} {:>10} {:>10}\n", "pass", "gpu med ms", "gpu min", "gpu max", "cpu med ms", "fps");
    nlohmann::json j;
    j["scene"] = loaded.manifest.name;
    j["width"] = settings.width;
    j["height"] = settings.height;
    j["device"] = context.device_info().name;
    j["frames"] = frames;
    j["warmup"] = warmup;
    j["mode"] = setup.direct ? direct_flags.mode : "gbuffer";
    for (const std::string& name : order) {
      Stats g = stats_of(gpu[name]), c = stats_of(cpu[name]);
      double fps = g.median > 0 ? 1000.0 / g.median : 0.0;
      fmt::print("{:<24} {:>10.3f} {:>10.3f} {:>10.3f} {:>10.3f} {:>10.1f}\n", name, g.median, g.min, g.max, c.median, fps);
      j["passes"].push_back({{"name", name},
                             {"gpu_ms", {{"median", g.median}, {"min", g.min}, {"max", g.max}}},
                             {"cpu_ms", {{"median", c.median}, {"min", c.min}, {"max", c.max}}},
                             {"fps", fps}});
    }
    Stats fg = stats_of(frame_gpu), fw = stats_of(frame_wall);
    fmt::print("{:<24} {:>10.3f} {:>10.3f} {:>10.3f} {:>10} {:>10.1f}\n", "frame (gpu)", fg.median, fg.min, fg.max, "",
               fg.median > 0 ? 1000.0 / fg.median : 0.0);
    fmt::print("{:<24} {:>10.3f} {:>10.3f} {:>10.3f} {:>10} {:>10.1f}\n", "frame (wall, host)", fw.median, fw.min, fw.max, "",
               fw.median > 0 ? 1000.0 / fw.median : 0.0);
    for (const std::string& c : last.culled) fmt::print("{:<24} culled\n", c);
    fmt::print("device memory: peak {:.1f} MiB used, {:.1f} MiB reserved\n", double(last.memory.peak_used_bytes) / (1 << 20),
               double(last.memory.peak_reserved_bytes) / (1 << 20));
    j["frame_gpu_ms"] = {{"median", fg.median}, {"min", fg.min}, {"max", fg.max}};
    j["frame_wall_ms"] = {{"median", fw.median}, {"min", fw.min}, {"max", fw.max}};
    j["fps_gpu"] = fg.median > 0 ? 1000.0 / fg.median : 0.0;
    j["culled"] = last.culled;
    j["peak_device_memory_bytes"] = last.memory.peak_used_bytes;
    if (!json_path.empty()) {
      std::ofstream f(json_path);
      if (!f) throw Error(fmt::format("--json {}: cannot open for writing", json_path));
      f << j.dump(2) << "\n";
      fmt::print("time: wrote {}\n", json_path);
    }
    if (context.validation_message_count())
      throw Error(fmt::format("{} Vulkan validation message(s) (printed above)", context.validation_message_count()));
    return 0;
  });
}
