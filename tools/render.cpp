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
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "image/image_io.h"
#include "image/png_srgb8.h"
#include "direct_setup.h"
#include "tool_common.h"

namespace fs = std::filesystem;
using namespace sgb;

int main(int argc, char** argv) {
  CLI::App app{"sgbounce batch renderer: renders a scene to a float EXR", "render"};
  std::string scene = SGB_DEFAULT_SCENE;
  std::string environment;
  std::string out;
  std::string preview;
  std::string dump_graph;
  uint32_t width = 0, height = 0;
  float exposure = 0.0f;
  bool exposure_set = false;
  bool half = false;
  bool no_aovs = false;
  tools::DeviceFlags device;
  tools::DirectFlags direct_flags;
  app.add_option("--scene,-s,scene", scene, "scene manifest (.json) or environment map (.hdr, .exr)")->capture_default_str();
  app.add_option("--out,-o,--outfile", out, "output EXR (default: out/<scene name>.exr)");
  app.add_option("--width,-W", width, "image width in pixels (default: the manifest's)")->check(CLI::Range(1u, kMaxImageSide));
  app.add_option("--height,-H", height, "image height in pixels (default: the manifest's)")->check(CLI::Range(1u, kMaxImageSide));
  app.add_option("--preview", preview, "also write a tone-mapped PNG preview to this file");
  app.add_option_function<float>("--exposure", [&](float v) { exposure = v; exposure_set = true; },
                                 "preview exposure in EV (default: the manifest's)")
      ->check(CLI::Range(-64.0f, 64.0f));
  app.add_flag("--no-aovs", no_aovs, "write only the radiance (R, G, B, A), not the G-buffer layers");
  app.add_flag("--half", half, "store half floats instead of float32 (values above 65504 become Inf)");
  app.add_option("--dump-graph", dump_graph, "write the compiled render graph to this file (Graphviz when it ends in .dot, text otherwise)");
  tools::add_direct_flags(app, direct_flags);
  tools::add_device_flags(app, device);
  tools::add_environment_flag(app, environment);
  app.set_version_flag("--version", SGB_VERSION);

  return tools::run(app, argc, argv, [&]() -> int {
    tools::LoadedScene loaded = tools::load_scene_and_environment(scene, width, height, environment);
    const SceneManifest& m = loaded.manifest;
    if (out.empty()) out = (fs::path("out") / (m.name + ".exr")).string();
    if (fs::path(out).extension() != ".exr")
      throw InputError(fmt::format("--out {}: the output must be an .exr file", out));
    if (!preview.empty() && fs::path(preview).extension() != ".png")
      throw InputError(fmt::format("--preview {}: the preview must be a .png file", preview));
    for (const std::string& p : {out, preview, dump_graph})
      if (!p.empty() && fs::path(p).has_parent_path()) fs::create_directories(fs::path(p).parent_path());

    // Checked before any work, so that bad bake settings lose nothing.
    tools::DirectSetup setup = tools::check_direct(direct_flags, loaded, scene);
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
    FrameSettings settings = tools::frame_settings(loaded);
    tools::apply_direct(setup, direct_flags, settings);
    settings.read_direct_aovs = direct && !no_aovs;
    settings.read_indirect_aovs = setup.indirect && !no_aovs;
    settings.read_aovs = !no_aovs && renderer.bvh_stats() != nullptr;
    if (exposure_set) settings.exposure_ev = exposure;
    settings.read_preview = !preview.empty();
    settings.dump_graph = !dump_graph.empty();
    FrameResult frame = renderer.render(settings);

    nlohmann::json settings_json = {
        {"scene", m.source},     {"environment", m.environment_path}, {"width", settings.width},
        {"height", settings.height}, {"env_rotation_deg", settings.env_rotation_deg},
        {"env_intensity", settings.env_intensity}, {"yfov_deg", settings.camera.yfov_deg},
        {"gltf", m.gltf_path},
        {"eye", {settings.camera.eye.x, settings.camera.eye.y, settings.camera.eye.z}},
        {"target", {settings.camera.target.x, settings.camera.target.y, settings.camera.target.z}},
        {"up", {settings.camera.up.x, settings.camera.up.y, settings.camera.up.z}}};
    std::vector<ImageAttribute> meta = {
        ImageAttribute::string("sgbounce:version", SGB_VERSION),
        ImageAttribute::string("sgbounce:scene", m.name),
        ImageAttribute::string("sgbounce:settings", settings_json.dump()),
        ImageAttribute::string("sgbounce:device", context.device_info().name),
        ImageAttribute::real("render:gpuTotalMs", frame.report.gpu_total_ms),
    };
    for (const graph::PassTiming& t : frame.report.passes) {
      meta.push_back(ImageAttribute::real("render:passMs:" + t.name, t.gpu_ms));
      meta.push_back(ImageAttribute::real("render:passCpuMs:" + t.name, t.cpu_ms));
    }
    meta.push_back(ImageAttribute::string("sgbounce:mode", direct ? direct_flags.mode : "gbuffer"));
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
      meta.push_back(ImageAttribute::integer("sgbounce:bakeFromCache", bake_hit ? 1 : 0));
    }
    if (const BvhStats* bvh = renderer.bvh_stats()) {
      meta.push_back(ImageAttribute::integer("sgbounce:bvhNodes", bvh->node_count));
      meta.push_back(ImageAttribute::integer("sgbounce:bvhDepth", bvh->max_depth));
      meta.push_back(ImageAttribute::real("sgbounce:bvhSahCost", bvh->sah_cost));
      meta.push_back(ImageAttribute::real("sgbounce:bvhBuildMs", bvh->build_ms));
    }
    std::vector<std::string> channels = {"R", "G", "B", "A"};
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
      channels.insert(channels.end(), names.begin(), names.end());
    };
    if (frame.aovs) append_layers(*frame.aovs, aov_channel_names());
    if (frame.direct_aovs) append_layers(*frame.direct_aovs, direct_aov_channel_names());
    if (frame.indirect_aovs) append_layers(*frame.indirect_aovs, indirect_aov_channel_names());
    write_exr(out, image, meta, ExrWriteOptions{half, channels});
    fmt::print("render: wrote {} ({}x{}, scene '{}', {}{} on {})\n", out, settings.width, settings.height, m.name,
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
                 pixels ? 100.0 * share / pixels : 0.0, direct_flags.fallback == "on" ? "fell back" : "were lost on screen");
    }
    if (direct)
      fmt::print("  direct: {} lobes ({} {}: fit error {:.3f}, energy error {:+.4f}), cosine {}, specular {}, shadows {}, "
                 "sun shadows {}\n",
                 lobes, fit_hit ? "read from" : "fitted into", env_cache, fit->fit_error, fit->energy_error, cosine,
                 frame.specular ? "on" : (direct_flags.specular == "off" ? "off (--specular off)" : "off (no glossy material)"),
                 frame.shadowed ? "from the bake" : "off (--bake off)", direct_flags.sun_shadows);
    else if (loaded.scene)
      fmt::print("  note: --mode gbuffer: surfaces are not shaded (radiance 0 where geometry is hit)\n");
    for (const graph::PassTiming& t : frame.report.passes)
      fmt::print("  pass {:<22} gpu {:8.3f} ms   cpu {:7.3f} ms\n", t.name, t.gpu_ms, t.cpu_ms);
    for (const std::string& c : frame.report.culled) fmt::print("  pass {:<22} culled (output not requested)\n", c);
    if (!preview.empty()) {
      write_png_srgb8(preview, settings.width, settings.height, *frame.preview_rgba8);
      fmt::print("render: wrote preview {}\n", preview);
    }
    if (!dump_graph.empty()) {
      std::FILE* f = std::fopen(dump_graph.c_str(), "w");
      if (!f) throw Error(fmt::format("--dump-graph {}: cannot open for writing", dump_graph));
      std::fputs((fs::path(dump_graph).extension() == ".dot" ? frame.graph_dot : frame.graph_dump).c_str(), f);
      std::fclose(f);
      fmt::print("render: wrote graph dump {}\n", dump_graph);
    }
    if (context.validation_message_count())
      throw Error(fmt::format("{} Vulkan validation message(s) (printed above)", context.validation_message_count()));
    return 0;
  });
}
