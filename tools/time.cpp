// time: the timing harness. Warm-up frames first (lavapipe compiles each pipeline at its first
// dispatch; the first frame also runs the once-per-scene passes), then N frames; per pass the
// median, 95th percentile, minimum and maximum GPU and CPU times and the frame rate, the peak
// device and host memory, as a table and optionally as JSON. `time --compare A.json B.json` reads
// two such files (a before and an after) and prints each pass's ratio B/A. --env-spin times dynamic
// lighting: the environment turns from frame to frame, so the per-rotation passes run in each.
#include <fmt/format.h>
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "direct_setup.h"
#include "tool_common.h"

using namespace sgb;

namespace {

struct Stats {
  double median = 0, p95 = 0, min = 0, max = 0;
};

Stats stats_of(std::vector<double> v) {
  Stats s;
  if (v.empty()) return s;
  s.median = tools::median(v);
  std::sort(v.begin(), v.end());
  size_t n = v.size();
  // Nearest rank: the smallest value with at least 95% of the frames at or below it.
  s.p95 = v[size_t(std::ceil(0.95 * double(n))) - 1];
  s.min = v.front();
  s.max = v.back();
  return s;
}

nlohmann::json to_json(const Stats& s) {
  return {{"median", s.median}, {"p95", s.p95}, {"min", s.min}, {"max", s.max}};
}

nlohmann::json read_timing(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw InputError(fmt::format("--compare {}: cannot open (expected a JSON file written by time --json)", path));
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(f);
  } catch (const nlohmann::json::parse_error& e) {
    throw InputError(fmt::format("--compare {}: not valid JSON ({})", path, e.what()));
  }
  const auto need = [&](bool ok, const std::string& what) {
    if (!ok)
      throw InputError(fmt::format("--compare {}: {} (expected a file written by time --json; rerun time with --json)", path,
                                   what));
  };
  need(j.is_object() && j.value("tool", "") == "sgbounce time", "not a timing file: no \"tool\": \"sgbounce time\"");
  need(j.contains("passes") && j["passes"].is_array(), "no \"passes\" array");
  need(j.contains("frame_gpu_ms") && j["frame_gpu_ms"].is_object(), "no \"frame_gpu_ms\" object");
  for (const auto& p : j["passes"])
    need(p.is_object() && p.contains("name") && p["name"].is_string() && p.contains("gpu_ms") &&
             p["gpu_ms"].contains("median") && p["gpu_ms"]["median"].is_number(),
         "a pass without a name or a gpu_ms.median");
  return j;
}

// Prints each pass's median and minimum in A and B and the ratios B/A (< 1: B is faster).
int compare_timings(const std::string& a_path, const std::string& b_path) {
  const nlohmann::json a = read_timing(a_path), b = read_timing(b_path);
  fmt::print("time --compare: A = {}, B = {}\n", a_path, b_path);
  for (const char* key : {"scene", "width", "height", "device", "mode", "settings"}) {
    const nlohmann::json va = a.value(key, nlohmann::json()), vb = b.value(key, nlohmann::json());
    if (va != vb) fmt::print("  note: {} differs: A {} / B {}\n", key, va.dump(), vb.dump());
  }
  fmt::print("{:<24} {:>11} {:>11} {:>8} {:>11} {:>11} {:>8}\n", "pass", "A med ms", "B med ms", "B/A", "A min ms",
             "B min ms", "B/A min");
  const auto ratio = [](double x, double y) { return x > 0 ? fmt::format("{:.3f}", y / x) : std::string("-"); };
  const auto row = [&](const std::string& name, const nlohmann::json* pa, const nlohmann::json* pb) {
    const auto cell = [](const nlohmann::json* p, const char* k) {
      return p ? fmt::format("{:.3f}", (*p)[k].get<double>()) : std::string("absent");
    };
    fmt::print("{:<24} {:>11} {:>11} {:>8} {:>11} {:>11} {:>8}\n", name, cell(pa, "median"), cell(pb, "median"),
               pa && pb ? ratio((*pa)["median"].get<double>(), (*pb)["median"].get<double>()) : "-", cell(pa, "min"),
               cell(pb, "min"), pa && pb ? ratio((*pa)["min"].get<double>(), (*pb)["min"].get<double>()) : "-");
  };
  std::vector<std::string> names;
  std::map<std::string, const nlohmann::json*> in_a, in_b;
  for (const auto& p : a["passes"]) {
    names.push_back(p["name"]);
    in_a[p["name"]] = &p["gpu_ms"];
  }
  for (const auto& p : b["passes"]) {
    if (!in_a.count(p["name"])) names.push_back(p["name"]);
    in_b[p["name"]] = &p["gpu_ms"];
  }
  for (const std::string& n : names) row(n, in_a.count(n) ? in_a[n] : nullptr, in_b.count(n) ? in_b[n] : nullptr);
  row("frame (gpu)", &a["frame_gpu_ms"], &b["frame_gpu_ms"]);
  if (a.contains("frame_wall_ms") && b.contains("frame_wall_ms")) row("frame (wall, host)", &a["frame_wall_ms"], &b["frame_wall_ms"]);
  const double fa = a["frame_gpu_ms"]["median"].get<double>(), fb = b["frame_gpu_ms"]["median"].get<double>();
  if (fa > 0 && fb > 0)
    fmt::print("frame: B takes {:.3f}x A's median GPU time ({} by {:.1f}%)\n", fb / fa, fb <= fa ? "faster" : "slower",
               100.0 * std::abs(1.0 - fb / fa));
  return 0;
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
  double env_spin = 0.0, fps = 24.0;
  app.add_option("--env-spin", env_spin,
                 "turn the environment about +Y at this many degrees per second of a sequence at --fps, frame to frame "
                 "(dynamic lighting: the per-frame vertex-visibility is then in every timed frame)")
      ->check(CLI::Range(-1e5, 1e5));
  app.add_option("--fps", fps, "frames per second of the sequence --env-spin turns")->check(CLI::Range(1e-3, 1e4))->capture_default_str();
  std::vector<std::string> compare;
  app.add_option("--compare", compare, "compare two JSON files of earlier runs (A B): per-pass ratios B/A; renders nothing")
      ->expected(2);
  tools::add_environment_flag(app, environment);
  tools::DirectFlags direct_flags;
  tools::add_direct_flags(app, direct_flags);
  tools::add_device_flags(app, device);

  return tools::run(app, argc, argv, [&]() -> int {
    if (!compare.empty()) return compare_timings(compare[0], compare[1]);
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

    // With --env-spin, frame i of the run (warm-up included) shows the environment turned by
    // env_spin * i / fps, as render --frames would.
    const float base_rotation = settings.env_rotation_deg;
    uint32_t frame_index = 0;
    const auto next_frame = [&]() {
      if (env_spin != 0.0)
        settings.env_rotation_deg = float(std::fmod(double(base_rotation) + env_spin * double(frame_index) / fps, 360.0));
      ++frame_index;
      return renderer.render(settings);
    };
    for (uint32_t i = 0; i < warmup; ++i) next_frame();

    std::vector<std::string> order;
    std::map<std::string, std::vector<double>> gpu, cpu;
    std::vector<double> frame_gpu, frame_wall;
    graph::ExecutionReport last;
    for (uint32_t i = 0; i < frames; ++i) {
      auto t0 = std::chrono::steady_clock::now();
      FrameResult r = next_frame();
      frame_wall.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      frame_gpu.push_back(r.report.gpu_total_ms);
      for (const graph::PassTiming& t : r.report.passes) {
        if (!gpu.count(t.name)) order.push_back(t.name);
        gpu[t.name].push_back(t.gpu_ms);
        cpu[t.name].push_back(t.cpu_ms);
      }
      last = std::move(r.report);
    }

    const std::string summary =
        mode_summary(setup, direct_flags) +
        (env_spin != 0.0 ? fmt::format(", environment turning at {:g} deg/s at {:g} fps", env_spin, fps) : "");
    fmt::print("time: scene '{}' {}x{} on {} ({}), {} warm-up + {} timed frames, mode {}\n", loaded.manifest.name,
               settings.width, settings.height, context.device_info().name, vk::to_string(context.device_info().type), warmup,
               frames, summary);
    fmt::print("{:<24} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}\n", "pass", "gpu med ms", "gpu p95", "gpu min",
               "gpu max", "cpu med ms", "cpu p95", "fps");
    nlohmann::json j;
    j["tool"] = "sgbounce time";
    j["version"] = SGB_VERSION;
    j["settings"] = summary;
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
      fmt::print("{:<24} {:>10.3f} {:>10.3f} {:>10.3f} {:>10.3f} {:>10.3f} {:>10.3f} {:>10.1f}\n", name, g.median, g.p95,
                 g.min, g.max, c.median, c.p95, fps);
      // runs: the timed frames the pass ran in (once-per-lighting passes run in fewer, or none).
      j["passes"].push_back(
          {{"name", name}, {"runs", gpu[name].size()}, {"gpu_ms", to_json(g)}, {"cpu_ms", to_json(c)}, {"fps", fps}});
    }
    Stats fg = stats_of(frame_gpu), fw = stats_of(frame_wall);
    fmt::print("{:<24} {:>10.3f} {:>10.3f} {:>10.3f} {:>10.3f} {:>10} {:>10} {:>10.1f}\n", "frame (gpu)", fg.median, fg.p95,
               fg.min, fg.max, "", "", fg.median > 0 ? 1000.0 / fg.median : 0.0);
    fmt::print("{:<24} {:>10.3f} {:>10.3f} {:>10.3f} {:>10.3f} {:>10} {:>10} {:>10.1f}\n", "frame (wall, host)", fw.median,
               fw.p95, fw.min, fw.max, "", "", fw.median > 0 ? 1000.0 / fw.median : 0.0);
    for (const std::string& c : last.culled) fmt::print("{:<24} culled\n", c);
    struct rusage usage {};
    ::getrusage(RUSAGE_SELF, &usage);
    const double host_peak_mib = double(usage.ru_maxrss) / 1024.0;  // Linux reports KiB
    fmt::print("memory: device peak {:.1f} MiB used by the graph, {:.1f} MiB reserved; host peak resident {:.1f} MiB\n",
               double(last.memory.peak_used_bytes) / (1 << 20), double(last.memory.peak_reserved_bytes) / (1 << 20),
               host_peak_mib);
    j["frame_gpu_ms"] = to_json(fg);
    j["frame_wall_ms"] = to_json(fw);
    j["peak_device_reserved_bytes"] = last.memory.peak_reserved_bytes;
    j["peak_host_resident_bytes"] = uint64_t(usage.ru_maxrss) * 1024u;
    j["fps_gpu"] = fg.median > 0 ? 1000.0 / fg.median : 0.0;
    j["culled"] = last.culled;
    j["peak_device_memory_bytes"] = last.memory.peak_used_bytes;
    if (!json_path.empty()) {
      // Written whole or not at all: a temporary file renamed over the target.
      const std::string text = j.dump(2) + "\n";
      tools::write_file_atomically(json_path, text.data(), text.size(), "--json");
      fmt::print("time: wrote {}\n", json_path);
    }
    if (context.validation_message_count())
      throw Error(fmt::format("{} Vulkan validation message(s) (printed above)", context.validation_message_count()));
    return 0;
  });
}
