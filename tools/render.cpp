// render: the headless batch renderer. Renders a scene (manifest or environment map) to a
// float EXR with the settings and per-pass times in its header; prints where it wrote. With
// geometry, the EXR also holds the G-buffer as AOV layers (P, N, Ng, Z, albedo, triangle_id,
// material_id, bary) unless --no-aovs is given.
//
// Modes: --mode combined (the default with geometry) shades the G-buffer with SG direct light
// (issue 6: the environment fitted as --lobes K SGs, engine/lighting/env_sg.h, cached next to the
// bake cache; the glTF BRDF as SGs; shadows from the bake's visibility) plus one bounce of indirect
// light (issue 7: the indirect-gather pass through the bake's distance maps); --mode direct and
// --mode indirect render either part alone; --mode gbuffer keeps the unshaded G-buffer (radiance 0
// on geometry). The EXR then also holds the passes' layers (diffuse, specLobe, specColor; direct,
// indirect, fallback).
//
// The bake (bake/bake_service.h): with --bake on, render loads the scene's bake from the cache
// that `bake` fills (the same folder by default, --bake-cache), and bakes and stores it there when
// the cache lacks it. --bake auto (the default) does so when a pass of the frame reads the bake
// (the direct pass's shadows); --bake off renders direct light unshadowed. On a CPU
// Vulkan device (lavapipe) the maps are traced with Embree (7x faster there, NOTES.md issue 5);
// on a GPU with the compute bake. Both trace the same rays and share cache entries.
//
// Sequences (issue 8): --frames A-B renders frames A to B (scene/sequence.h: frame f at time
// (f - 1) / fps; the camera follows the glTF file's animation of its camera node or the manifest's
// orbit, the environment turns at its speed) into --out with Blender's '#' padding, each frame a
// multi-layer EXR with its frame number, time, camera and per-pass times in the header. The bake
// and the SG fit are made once: a turned environment only rotates the lobes. Writes are atomic;
// --skip-existing skips frames whose file is already there whole, so an interrupted sequence
// resumes. Ctrl-C stops after the frame being rendered. A progress line with the ETA goes to
// stderr on a terminal (a line per frame otherwise), a summary at the end.
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "image/image_io.h"
#include "image/png_srgb8.h"
#include "direct_setup.h"
#include "scene/sequence.h"
#include "tool_common.h"

namespace fs = std::filesystem;
using namespace sgb;

namespace {

std::atomic<int> g_interrupts{0};

extern "C" void on_interrupt(int) {
  // The first Ctrl-C finishes the frame being rendered (its file stays whole); a second one kills.
  if (g_interrupts.fetch_add(1) >= 1) {
    std::signal(SIGINT, SIG_DFL);
    std::signal(SIGTERM, SIG_DFL);
    std::raise(SIGINT);
  }
}

// Whether `path` already holds this frame whole: an EXR that reads back completely (pixels
// included), of the expected size and layers, written for this frame. Writes are atomic, so a file
// under the target name is whole unless something else wrote it; the read checks that too.
bool frame_is_complete(const std::string& path, uint32_t width, uint32_t height, size_t channels, int frame,
                       std::string& why) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return false;
  try {
    ExrContents c = read_exr(path, ExrReadOptions{uint64_t(1) << 28, true});
    if (c.image.width != width || c.image.height != height) {
      why = fmt::format("it is {}x{}, not {}x{}", c.image.width, c.image.height, width, height);
      return false;
    }
    if (c.channel_names.size() != channels) {
      why = fmt::format("it has {} channels, not the {} of these settings", c.channel_names.size(), channels);
      return false;
    }
    for (const ImageAttribute& a : c.metadata)
      if (a.name == "sgbounce:frame" && a.type == ImageAttribute::Type::Int) {
        if (a.i == frame) return true;
        why = fmt::format("it holds frame {}", a.i);
        return false;
      }
    why = "it has no sgbounce:frame attribute (not written by a render of this sequence)";
  } catch (const std::exception& e) {
    why = fmt::format("it does not read back ({})", e.what());
  }
  return false;
}

// An accumulation's state beside its EXR (<out>.accum, render --resume): the double sums in frame
// order, so that resuming gives the image one run would have. Layout (this machine's byte order):
// "SGBACC01", u32 key length, the key (the settings the frames depend on), u32 width, height,
// channels, frames, has_aa, f64 gpu_ms, then f64 sum, sum_sq [width * height * channels] and
// aa_samples [width * height] when has_aa.
constexpr char kStateMagic[8] = {'S', 'G', 'B', 'A', 'C', 'C', '0', '1'};

void write_accumulation_state(const std::string& path, const std::string& key, const AccumulationState& st) {
  std::string bytes(kStateMagic, sizeof kStateMagic);
  const auto put = [&](const void* p, size_t n) { bytes.append(static_cast<const char*>(p), n); };
  const auto u32 = [&](uint32_t v) { put(&v, 4); };
  u32(uint32_t(key.size()));
  put(key.data(), key.size());
  u32(st.width), u32(st.height), u32(st.channels), u32(st.frames), u32(st.aa_samples.empty() ? 0u : 1u);
  put(&st.gpu_ms, 8);
  put(st.sum.data(), st.sum.size() * 8);
  put(st.sum_sq.data(), st.sum_sq.size() * 8);
  put(st.aa_samples.data(), st.aa_samples.size() * 8);
  tools::write_file_atomically(path, bytes.data(), bytes.size(), "render: the accumulation state");
}

// The state in `path` when it exists and was made with `key`; nullopt (and `why`) otherwise.
std::optional<AccumulationState> read_accumulation_state(const std::string& path, const std::string& key,
                                                         std::string& why) {
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    why = "there is no state to resume";
    return std::nullopt;
  }
  std::ifstream f(path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  size_t at = 0;
  const auto truncated = [&]() {
    return InputError(fmt::format("{}: the accumulation state is truncated or damaged ({} bytes); delete it to start "
                                  "again", path, bytes.size()));
  };
  const auto get = [&](void* p, size_t n) {
    if (bytes.size() - at < n) throw truncated();
    std::memcpy(p, bytes.data() + at, n);
    at += n;
  };
  char magic[8];
  get(magic, 8);
  if (std::memcmp(magic, kStateMagic, 8) != 0)
    throw InputError(fmt::format("{}: not an accumulation state written by render --resume; delete or move it", path));
  uint32_t key_size = 0;
  get(&key_size, 4);
  if (key_size > bytes.size()) throw truncated();
  std::string stored(key_size, '\0');
  get(stored.data(), key_size);
  if (stored != key) {
    why = "it was made with other settings";
    return std::nullopt;
  }
  AccumulationState st;
  uint32_t has_aa = 0;
  get(&st.width, 4), get(&st.height, 4), get(&st.channels, 4), get(&st.frames, 4), get(&has_aa, 4);
  get(&st.gpu_ms, 8);
  const size_t texels = size_t(st.width) * st.height * st.channels;
  if (st.frames == 0 || texels == 0 || texels > bytes.size()) throw truncated();
  st.sum.resize(texels), st.sum_sq.resize(texels);
  get(st.sum.data(), texels * 8);
  get(st.sum_sq.data(), texels * 8);
  if (has_aa) {
    st.aa_samples.resize(size_t(st.width) * st.height);
    get(st.aa_samples.data(), st.aa_samples.size() * 8);
  }
  if (at != bytes.size())
    throw InputError(fmt::format("{}: the accumulation state has {} bytes after its end; delete it to start again", path,
                                 bytes.size() - at));
  return st;
}

std::string seconds(double s) { return s < 100.0 ? fmt::format("{:.1f} s", s) : tools::format_duration(s); }

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"sgbounce batch renderer: renders a scene, or a sequence of frames, to float EXRs", "render"};
  std::string scene = SGB_DEFAULT_SCENE;
  std::string environment;
  std::string out;
  std::string preview;
  std::string dump_graph;
  std::string frames_text;
  bool skip_existing = false;
  SequenceOverrides overrides;
  std::string camera_motion;
  uint32_t width = 0, height = 0;
  float exposure = 0.0f;
  bool exposure_set = false;
  bool half = false;
  bool no_aovs = false;
  uint32_t accumulate = 0;
  double time_budget = 0.0;
  bool resume = false;
  tools::DeviceFlags device;
  tools::DirectFlags direct_flags;
  app.add_option("--scene,-s,scene", scene, "scene manifest (.json) or environment map (.hdr, .exr)")->capture_default_str();
  app.add_option("--out,-o,--outfile", out,
                 "output EXR (default: out/<scene name>.exr; with --frames, out/<scene name>_####.exr); the last "
                 "run of '#' becomes the zero-padded frame number, a path without '#' gets 4 digits before .exr");
  app.add_option("--frames", frames_text,
                 "render the frames A-B (or one frame N) of the manifest's animation: frame f at time (f - 1) / fps");
  app.add_flag("--skip-existing", skip_existing,
               "with --frames: skip frames whose EXR is already written whole (to resume an interrupted sequence)");
  app.add_option_function<double>("--fps", [&](double v) { overrides.fps = v; }, "frames per second (default: the manifest's, or 24)")
      ->check(CLI::Range(1e-3, 1e4));
  app.add_option_function<double>("--env-spin", [&](double v) { overrides.environment_deg_per_s = v; },
                                   "turn the environment about +Y at this many degrees per second (default: the manifest's)")
      ->check(CLI::Range(-1e5, 1e5));
  app.add_option_function<double>("--orbit", [&](double v) { overrides.orbit_deg_per_s = v; },
                                   "orbit the camera at this many degrees per second (about the manifest's orbit axis and "
                                   "centre; default +Y through the centre of the scene's bounds)")
      ->check(CLI::Range(-1e5, 1e5));
  app.add_option("--camera-motion", camera_motion,
                 "auto (the glTF camera animation, else the manifest's orbit, else none), gltf, orbit or static")
      ->check(CLI::IsMember({"auto", "gltf", "orbit", "static"}));
  app.add_option("--width,-W", width, "image width in pixels (default: the manifest's)")->check(CLI::Range(1u, kMaxImageSide));
  app.add_option("--height,-H", height, "image height in pixels (default: the manifest's)")->check(CLI::Range(1u, kMaxImageSide));
  app.add_option("--preview", preview,
                 "also write tone-mapped PNG previews: 'png' puts one next to each EXR, a .png path (with '#' for the "
                 "frame number in sequences) names them");
  app.add_option_function<float>("--exposure", [&](float v) { exposure = v; exposure_set = true; },
                                 "preview exposure in EV (default: the manifest's)")
      ->check(CLI::Range(-64.0f, 64.0f));
  app.add_option("--accumulate", accumulate,
                 "progressive still: average N frames, each with new sub-pixel positions and new indirect samples; the EXR "
                 "adds each pixel's variance estimate (variance.R/G/B) and the frame count")
      ->check(CLI::Range(1u, 1u << 20));
  app.add_option("--time-budget", time_budget,
                 "progressive still: keep accumulating frames while the next one fits in this many seconds of GPU time "
                 "(the passes' timestamps; pipeline compiles and the bake are not counted; with --accumulate N: at most N)")
      ->check(CLI::Range(0.001, 1e7));
  app.add_flag("--resume", resume,
               "progressive still: go on from the accumulation state beside the EXR (<out>.accum, written by every "
               "--resume run; made with the same settings) up to --accumulate N frames in all; the image equals one run "
               "of N frames bit for bit. Ctrl-C ends an accumulation after the current frame and writes both");
  app.add_flag("--no-aovs", no_aovs, "write only the radiance (R, G, B, A), not the G-buffer layers");
  app.add_flag("--half", half, "store half floats instead of float32 (values above 65504 become Inf)");
  app.add_option("--dump-graph", dump_graph, "write the compiled render graph to this file (Graphviz when it ends in .dot, text otherwise)");
  tools::add_direct_flags(app, direct_flags);
  tools::add_device_flags(app, device);
  tools::add_environment_flag(app, environment);
  app.set_version_flag("--version", SGB_VERSION);

  return tools::run(app, argc, argv, [&]() -> int {
    const bool sequence_mode = !frames_text.empty();
    if (!sequence_mode && skip_existing) throw InputError("--skip-existing applies to sequences: give --frames A-B");
    const bool accumulating = accumulate > 0 || time_budget > 0.0;
    if (accumulating && sequence_mode)
      throw InputError("--accumulate and --time-budget make progressive stills; they do not apply to --frames sequences");
    if (resume && !accumulating)
      throw InputError("--resume goes on with a progressive still: give --accumulate N (the frames in all) or --time-budget S");
    // Parsed before the scene loads: a typo in the range should not wait for a glTF file.
    const FrameRange range = sequence_mode ? parse_frame_range(frames_text) : FrameRange{};
    if (camera_motion == "auto") overrides.camera = SceneManifest::Animation::Camera::Auto;
    if (camera_motion == "gltf") overrides.camera = SceneManifest::Animation::Camera::Gltf;
    if (camera_motion == "orbit") overrides.camera = SceneManifest::Animation::Camera::Orbit;
    if (camera_motion == "static") overrides.camera = SceneManifest::Animation::Camera::Static;

    tools::LoadedScene loaded = tools::load_scene_and_environment(scene, width, height, environment);
    const SceneManifest& m = loaded.manifest;
    if (out.empty()) out = (fs::path("out") / (m.name + (sequence_mode ? "_####.exr" : ".exr"))).string();
    if (fs::path(out).extension() != ".exr")
      throw InputError(fmt::format("--out {}: the output must be an .exr file", out));
    if (preview == "png") {
      preview = (fs::path(out).parent_path() / fs::path(out).stem()).string() + ".png";
    } else if (!preview.empty() && fs::path(preview).extension() != ".png") {
      throw InputError(fmt::format("--preview {}: expected 'png' (a preview next to each EXR) or a path ending in .png",
                                   preview));
    }

    // Every frame's state and paths, checked before any work (bad input loses nothing).
    struct Job {
      SequenceFrame state;
      std::string path, preview_path;
    };
    std::vector<Job> jobs;
    std::optional<Sequence> sequence;
    if (sequence_mode) {
      sequence.emplace(m, loaded.scene ? &*loaded.scene : nullptr, overrides);
      for (int f = range.first; f <= range.last; ++f)
        jobs.push_back({sequence->at(f), frame_path(out, f), preview.empty() ? "" : frame_path(preview, f)});
      if (jobs.size() > 1 && jobs[0].path == jobs[1].path)
        throw InputError(fmt::format("--out {}: every frame would go to the same file", out));
    } else {
      SequenceFrame still;
      still.camera = loaded.camera;
      still.env_rotation_deg = m.env_rotation_deg;
      jobs.push_back({still, out, preview});
    }
    for (const std::string& p : {jobs.front().path, jobs.front().preview_path, dump_graph})
      if (!p.empty() && fs::path(p).has_parent_path()) fs::create_directories(fs::path(p).parent_path());

    tools::DirectSetup setup = tools::check_direct(direct_flags, loaded, scene);
    FrameSettings settings = tools::frame_settings(loaded);
    if (exposure_set) settings.exposure_ev = exposure;

    // The layers each frame's EXR holds, known before rendering: --skip-existing compares them.
    const bool has_geometry = loaded.scene && !loaded.scene->triangles.empty();
    std::vector<std::string> channels = {"R", "G", "B", "A"};
    if (!no_aovs && has_geometry) {
      const auto add = [&](const std::vector<std::string>& names) { channels.insert(channels.end(), names.begin(), names.end()); };
      add(aov_channel_names());
      if (setup.direct) add(direct_aov_channel_names());
      if (setup.indirect) add(indirect_aov_channel_names());
    }
    const bool aa_on = direct_flags.aa != "off" && direct_flags.pixel_samples > 1 && has_geometry;
    // (--no-aovs: the radiance alone.)
    if (aa_on && !no_aovs) channels.push_back("aaSamples");
    if (accumulating && !no_aovs) channels.insert(channels.end(), {"variance.R", "variance.G", "variance.B"});
    uint32_t skipped = 0;
    if (skip_existing) {
      std::vector<Job> todo;
      for (Job& j : jobs) {
        std::string why;
        if (frame_is_complete(j.path, settings.width, settings.height, channels.size(), j.state.frame, why)) {
          ++skipped;
          continue;
        }
        if (!why.empty()) fmt::print("render: frame {}: {} exists but {}; rendering it again\n", j.state.frame, j.path, why);
        todo.push_back(std::move(j));
      }
      jobs = std::move(todo);
      if (jobs.empty()) {
        fmt::print("render: all {} frames of {}-{} are already written under {}; nothing to do\n", skipped, range.first,
                   range.last, out);
        return 0;
      }
    }

    vk::Context context(tools::context_options(device));
    FrameRenderer renderer(context);
    renderer.set_environment(loaded.environment);
    if (loaded.scene) renderer.set_scene(*loaded.scene);
    tools::prepare_direct(setup, direct_flags, loaded, context, renderer);
    const bool direct = setup.direct;
    const auto& baked = setup.baked;
    const std::string& bake_path = setup.bake_path;
    const bool bake_hit = setup.bake_hit;
    const auto& fit = setup.fit;
    const bool fit_hit = setup.fit_hit;
    const uint32_t lobes = direct_flags.lobes;
    const std::string& cosine = direct_flags.cosine;
    const std::string& env_cache = direct_flags.env_cache;
    tools::apply_direct(setup, direct_flags, settings);
    settings.read_direct_aovs = direct && !no_aovs;
    settings.read_indirect_aovs = setup.indirect && !no_aovs;
    settings.read_aovs = !no_aovs && renderer.bvh_stats() != nullptr;
    settings.read_aa_samples = aa_on && !no_aovs;

    if (sequence_mode) {
      fmt::print("render: frames {}-{} of scene '{}' ({}x{}) to {}: {}\n", range.first, range.last, m.name, settings.width,
                 settings.height, out, sequence->describe());
      if (skipped) fmt::print("  skipping {} frame(s) already written; {} to render\n", skipped, jobs.size());
      std::signal(SIGINT, on_interrupt);
      std::signal(SIGTERM, on_interrupt);
    }
    const bool terminal = ::isatty(STDERR_FILENO) == 1;
    const auto t_start = std::chrono::steady_clock::now();
    std::vector<double> frame_seconds;
    std::map<std::string, std::vector<double>> pass_ms;
    std::vector<std::string> pass_order;
    uint32_t written = 0;

    for (size_t job_index = 0; job_index < jobs.size(); ++job_index) {
      const Job& job = jobs[job_index];
      const auto t_frame = std::chrono::steady_clock::now();
      settings.camera = job.state.camera;
      settings.env_rotation_deg = job.state.env_rotation_deg;
      settings.read_preview = !job.preview_path.empty();
      const bool first = job_index == 0;
      settings.dump_graph = first && !dump_graph.empty();
      std::optional<AccumulatedFrame> accumulated;
      std::string state_path, state_key;  // --resume: where the state goes once the EXR is written
      if (accumulating) {
        state_path = job.path + ".accum";
        const std::string key = state_key = fmt::format("{} | version {} | scene {} | environment {} | mode {} | lobes {} | bake {}",
                                            accumulation_key(settings), SGB_VERSION, m.source, m.environment_path,
                                            direct ? direct_flags.mode : "gbuffer", direct ? lobes : 0u, bake_path);
        std::optional<AccumulationState> resumed;
        if (resume) {
          std::string why;
          resumed = read_accumulation_state(state_path, key, why);
          if (resumed)
            fmt::print("render: resuming the accumulation in {} ({} frame(s) so far)\n", state_path, resumed->frames);
          else
            fmt::print("render: {}: {}; accumulating from frame 0\n", state_path, why);
        }
        std::signal(SIGINT, on_interrupt);
        std::signal(SIGTERM, on_interrupt);
        accumulated = render_accumulated(renderer, settings, accumulate, time_budget, resumed ? &*resumed : nullptr,
                                         [] { return g_interrupts.load() > 0; });
        if (g_interrupts.load() > 0)
          fmt::print("render: interrupted after {} frame(s) in all; the image holds them{}\n", accumulated->frames,
                     resume ? " and --resume goes on from them" : "");
      }
      FrameResult frame = accumulated ? std::move(accumulated->first) : renderer.render(settings);
      if (accumulated) {
        frame.radiance = std::move(accumulated->radiance);
        frame.aa_samples = std::move(accumulated->aa_samples);
      }

      nlohmann::json settings_json = {
          {"scene", m.source},     {"environment", m.environment_path}, {"width", settings.width},
          {"height", settings.height}, {"env_rotation_deg", settings.env_rotation_deg},
          {"env_intensity", settings.env_intensity}, {"yfov_deg", settings.camera.yfov_deg},
          {"gltf", m.gltf_path},
          {"eye", {settings.camera.eye.x, settings.camera.eye.y, settings.camera.eye.z}},
          {"target", {settings.camera.target.x, settings.camera.target.y, settings.camera.target.z}},
          {"up", {settings.camera.up.x, settings.camera.up.y, settings.camera.up.z}},
          {"mode", direct ? direct_flags.mode : "gbuffer"},
          {"aa", aa_on ? direct_flags.aa : "off"},
          {"pixel_samples", aa_on ? direct_flags.pixel_samples : 1u},
          {"pixel_filter", aa_on || accumulating ? "box" : "pixel-centre"},
          {"background", !direct_flags.no_background}};
      if (accumulating) settings_json["accumulated_frames"] = accumulated->frames;
      if (direct) {
        settings_json["lobes"] = lobes;
        settings_json["cosine"] = cosine;
        settings_json["sun_shadows"] = direct_flags.sun_shadows;
      }
      if (setup.indirect) {
        settings_json["samples"] = direct_flags.samples;
        settings_json["hemisphere"] = direct_flags.hemisphere;
        settings_json["fallback"] = direct_flags.fallback;
        settings_json["interpolation"] = direct_flags.interpolation;
      }
      if (baked) {
        settings_json["bake_resolution"] = baked->parameters.map_resolution;
        settings_json["bake_terms"] = baked->terms;
      }
      std::vector<ImageAttribute> meta = {
          ImageAttribute::string("sgbounce:version", SGB_VERSION),
          ImageAttribute::string("sgbounce:scene", m.name),
          ImageAttribute::string("sgbounce:settings", settings_json.dump()),
          ImageAttribute::string("sgbounce:device", context.device_info().name),
          ImageAttribute::real("render:gpuTotalMs", frame.report.gpu_total_ms),
          ImageAttribute::integer("sgbounce:frame", job.state.frame),
          ImageAttribute::real("sgbounce:time", job.state.time_s),
      };
      if (sequence_mode) {
        meta.push_back(ImageAttribute::string("sgbounce:frameRange", fmt::format("{}-{}", range.first, range.last)));
        meta.push_back(ImageAttribute::real("sgbounce:fps", sequence->fps()));
        meta.push_back(ImageAttribute::string("sgbounce:animation", sequence->describe()));
      }
      for (const graph::PassTiming& t : frame.report.passes) {
        meta.push_back(ImageAttribute::real("render:passMs:" + t.name, t.gpu_ms));
        meta.push_back(ImageAttribute::real("render:passCpuMs:" + t.name, t.cpu_ms));
      }
      meta.push_back(ImageAttribute::string("sgbounce:mode", direct ? direct_flags.mode : "gbuffer"));
      meta.push_back(ImageAttribute::string("sgbounce:aa", aa_on ? direct_flags.aa : "off"));
      meta.push_back(ImageAttribute::integer("sgbounce:pixelSamples", aa_on ? int(direct_flags.pixel_samples) : 1));
      meta.push_back(ImageAttribute::string("sgbounce:pixelFilter", aa_on || accumulating ? "box" : "pixel-centre"));
      if (accumulated) {
        meta.push_back(ImageAttribute::integer("sgbounce:accumulatedFrames", int(accumulated->frames)));
        meta.push_back(ImageAttribute::integer("sgbounce:accumulatedFramesThisRun", int(accumulated->rendered)));
        meta.push_back(ImageAttribute::real("sgbounce:accumulateSeconds", accumulated->seconds));
        meta.push_back(ImageAttribute::real("sgbounce:accumulateGpuMs", accumulated->gpu_ms));
      }
      if (setup.indirect) meta.push_back(ImageAttribute::integer("sgbounce:samples", int(direct_flags.samples)));
      if (direct) {
        meta.push_back(ImageAttribute::integer("sgbounce:lobes", int(lobes)));
        meta.push_back(ImageAttribute::string("sgbounce:cosine", cosine));
        meta.push_back(ImageAttribute::integer("sgbounce:specular", frame.specular ? 1 : 0));
        meta.push_back(ImageAttribute::integer("sgbounce:shadows", frame.shadowed ? 1 : 0));
        meta.push_back(ImageAttribute::string("sgbounce:sunShadows", direct_flags.sun_shadows));
        meta.push_back(ImageAttribute::real("sgbounce:envFitError", fit->fit_error));
        meta.push_back(ImageAttribute::real("sgbounce:envEnergyError", fit->energy_error));
      }
      if (baked) {
        meta.push_back(ImageAttribute::string("sgbounce:bake", bake_path));
        // The cache key: the same id means the same geometry and bake settings.
        meta.push_back(ImageAttribute::string("sgbounce:bakeId", fs::path(bake_path).stem().string()));
        meta.push_back(ImageAttribute::integer("sgbounce:bakeFromCache", bake_hit ? 1 : 0));
      }
      if (const BvhStats* bvh = renderer.bvh_stats()) {
        meta.push_back(ImageAttribute::integer("sgbounce:bvhNodes", bvh->node_count));
        meta.push_back(ImageAttribute::integer("sgbounce:bvhDepth", bvh->max_depth));
        meta.push_back(ImageAttribute::real("sgbounce:bvhSahCost", bvh->sah_cost));
        meta.push_back(ImageAttribute::real("sgbounce:bvhBuildMs", bvh->build_ms));
      }
      std::vector<std::string> written_channels = {"R", "G", "B", "A"};
      ImageF image = std::move(*frame.radiance);
      // Radiance and AOV layers interleaved into one multi-layer image.
      const auto append_layers = [&](const ImageF& aovs, const std::vector<std::string>& names) {
        ImageF all(image.width, image.height, image.channels + aovs.channels);
        for (uint32_t y = 0; y < image.height; ++y)
          for (uint32_t x = 0; x < image.width; ++x) {
            for (uint32_t c = 0; c < image.channels; ++c) all.at(x, y, c) = image.at(x, y, c);
            for (uint32_t c = 0; c < aovs.channels; ++c) all.at(x, y, image.channels + c) = aovs.at(x, y, c);
          }
        image = std::move(all);
        written_channels.insert(written_channels.end(), names.begin(), names.end());
      };
      if (frame.aovs) append_layers(*frame.aovs, aov_channel_names());
      if (frame.direct_aovs) append_layers(*frame.direct_aovs, direct_aov_channel_names());
      if (frame.indirect_aovs) append_layers(*frame.indirect_aovs, indirect_aov_channel_names());
      if (frame.aa_samples) append_layers(*frame.aa_samples, {"aaSamples"});
      if (accumulated && !no_aovs) append_layers(accumulated->variance, {"variance.R", "variance.G", "variance.B"});
      if (written_channels != channels)
        throw Error(fmt::format("internal: the frame has layers {} where {} were expected", fmt::join(written_channels, " "),
                                fmt::join(channels, " ")));
      const uint32_t stale = remove_stale_temporaries(job.path) +
                             (job.preview_path.empty() ? 0u : remove_stale_temporaries(job.preview_path));
      if (stale && sequence_mode)
        fmt::print("render: frame {}: removed {} temporary file(s) left by an interrupted run\n", job.state.frame, stale);
      write_exr(job.path, image, meta, ExrWriteOptions{half, channels});
      // After the image: should this write fail, the next --resume goes on from the older state,
      // which is still a prefix of the same frames.
      if (accumulated && resume) write_accumulation_state(state_path, state_key, accumulated->state);
      if (!job.preview_path.empty()) write_png_srgb8(job.preview_path, settings.width, settings.height, *frame.preview_rgba8);
      ++written;
      for (const graph::PassTiming& t : frame.report.passes) {
        if (!pass_ms.count(t.name)) pass_order.push_back(t.name);
        pass_ms[t.name].push_back(t.gpu_ms);
      }
      frame_seconds.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t_frame).count());

      if (first) {
        // The details once: every frame of a sequence shares them.
        fmt::print("render: wrote {} ({}x{}, scene '{}', {}{} on {})\n", job.path, settings.width, settings.height, m.name,
                   m.gltf_path.empty() ? "" : fs::path(m.gltf_path).filename().string() + " under ",
                   fs::path(m.environment_path).filename().string(), context.device_info().name);
        if (frame.aovs) fmt::print("  layers: R G B A and the G-buffer AOVs {}\n", fmt::join(aov_channel_names(), " "));
        if (baked)
          fmt::print("  bake: {} {} (N_D {}, explained variance {:.4f}){}\n", bake_hit ? "read" : "baked and stored",
                     bake_path, baked->terms, baked->explained_variance,
                     bake_hit ? "" : fmt::format(" in {:.1f} s", baked->times.total_ms * 1e-3));
        if (frame.direct_aovs) fmt::print("  layers: the direct pass's {}\n", fmt::join(direct_aov_channel_names(), " "));
        if (frame.indirect_aovs) {
          fmt::print("  layers: the indirect pass's {}\n", fmt::join(indirect_aov_channel_names(), " "));
          double share = 0.0;
          uint32_t pixels = 0;
          const ImageF& ia = *frame.indirect_aovs;
          for (size_t i = 0; i < size_t(ia.width) * ia.height; ++i)
            if (frame.aovs && frame.aovs->texels[i * frame.aovs->channels + aov_channel("triangle_id")] >= 0.0f) {
              share += ia.texels[i * ia.channels + 6];
              ++pixels;
            }
          fmt::print("  indirect: {} samples per pixel, {} interpolation, fallback {}: {:.1f}% of the samples {}\n",
                     direct_flags.samples, direct_flags.interpolation, direct_flags.fallback,
                     pixels ? 100.0 * share / pixels : 0.0,
                     direct_flags.fallback == "on" ? "fell back" : "were lost on screen");
        }
        if (direct)
          fmt::print("  direct: {} lobes ({} {}: fit error {:.3f}, energy error {:+.4f}), cosine {}, specular {}, shadows {}, "
                     "sun shadows {}\n",
                     lobes, fit_hit ? "read from" : "fitted into", env_cache, fit->fit_error, fit->energy_error, cosine,
                     frame.specular ? "on" : (direct_flags.specular == "off" ? "off (--specular off)" : "off (no glossy material)"),
                     frame.shadowed ? "from the bake" : "off (--bake off)", direct_flags.sun_shadows);
        else if (loaded.scene)
          fmt::print("  note: --mode gbuffer: surfaces are not shaded (radiance 0 where geometry is hit)\n");
        if (!sequence_mode) {
          for (const graph::PassTiming& t : frame.report.passes)
            fmt::print("  pass {:<22} gpu {:8.3f} ms   cpu {:7.3f} ms\n", t.name, t.gpu_ms, t.cpu_ms);
          for (const std::string& c : frame.report.culled) fmt::print("  pass {:<22} culled (output not requested)\n", c);
        }
        if (!job.preview_path.empty()) fmt::print("render: wrote preview {}\n", job.preview_path);
        if (!dump_graph.empty()) {
          std::FILE* f = std::fopen(dump_graph.c_str(), "w");
          if (!f) throw Error(fmt::format("--dump-graph {}: cannot open for writing", dump_graph));
          std::fputs((fs::path(dump_graph).extension() == ".dot" ? frame.graph_dot : frame.graph_dump).c_str(), f);
          std::fclose(f);
          fmt::print("render: wrote graph dump {}\n", dump_graph);
        }
      }
      if (sequence_mode) {
        // The ETA from the frames after the first (the first compiles the pipelines and runs the
        // once-per-scene passes), once there are any.
        const size_t done = job_index + 1, left = jobs.size() - done;
        double per_frame = frame_seconds.back();
        if (frame_seconds.size() > 1) {
          per_frame = 0.0;
          for (size_t i = 1; i < frame_seconds.size(); ++i) per_frame += frame_seconds[i];
          per_frame /= double(frame_seconds.size() - 1);
        }
        const std::string line = fmt::format("frame {} ({}/{}) {:.2f} s{}", job.state.frame, done, jobs.size(),
                                             frame_seconds.back(), left ? ", ETA " + seconds(per_frame * double(left)) : "");
        if (terminal) fmt::print(stderr, "\r\033[Krender: {}", line);
        else fmt::print("render: {} -> {}\n", line, job.path);
        if (terminal && !left) fmt::print(stderr, "\r\033[K");
        std::fflush(stdout);
      }
      if (g_interrupts.load() > 0 && job_index + 1 < jobs.size()) {
        if (terminal) fmt::print(stderr, "\r\033[K");
        fmt::print("render: interrupted after frame {}: {} frame(s) written this run, {} not rendered; rerun with "
                   "--skip-existing to finish them\n",
                   job.state.frame, written, jobs.size() - job_index - 1);
        return 130;
      }
    }
    if (sequence_mode) {
      const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
      std::vector<double> sorted = frame_seconds;
      std::sort(sorted.begin(), sorted.end());
      fmt::print("render: {} frame(s) written, {} skipped, in {} ({:.3f} s per frame, median {:.3f}, max {:.3f}); "
                 "bake and SG fit made once\n",
                 written, skipped, seconds(total), total / double(written), sorted[sorted.size() / 2], sorted.back());
      fmt::print("  frames: {} .. {}\n", jobs.front().path, jobs.back().path);
      // The read-backs are many and small: one line for all of them.
      std::vector<double> readback_ms(written, 0.0);
      uint32_t readbacks = 0;
      for (const std::string& name : pass_order)
        if (name.rfind("readback-", 0) == 0) {
          ++readbacks;
          for (size_t i = 0; i < pass_ms[name].size() && i < readback_ms.size(); ++i) readback_ms[i] += pass_ms[name][i];
        }
      if (readbacks) {
        pass_order.erase(std::remove_if(pass_order.begin(), pass_order.end(),
                                        [](const std::string& n) { return n.rfind("readback-", 0) == 0; }),
                         pass_order.end());
        pass_order.push_back(fmt::format("readbacks ({} passes)", readbacks));
        pass_ms[pass_order.back()] = readback_ms;
      }
      for (const std::string& name : pass_order) {
        std::vector<double> v = pass_ms[name];
        std::sort(v.begin(), v.end());
        fmt::print("  pass {:<24} gpu median {:8.3f} ms, max {:8.3f} ms over {} frame(s)\n", name, v[v.size() / 2],
                   v.back(), v.size());
      }
    }
    if (context.validation_message_count())
      throw Error(fmt::format("{} Vulkan validation message(s) (printed above)", context.validation_message_count()));
    return 0;
  });
}
