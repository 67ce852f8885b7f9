// Golden images: small renders on the device compared with EXRs in tests/golden/data by relMSE
// and max-abs thresholds chosen per test. On failure the actual and diff images are written to
// <build>/test-output and named in the failure. Goldens are rewritten only with
// SGB_UPDATE_GOLDENS=1 (then look at the new image before committing it).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "bake/bake_service.h"
#include "frame/frame.h"
#include "lighting/gpu_lobes.h"
#include "gpu/gpu_test_support.h"
#include "image/environment_map.h"
#include "image/golden.h"
#include "scene/manifest.h"
#include "scene/scene.h"

namespace sgb {
namespace {

std::string golden_path(const std::string& name) { return std::string(SGB_TEST_DATA_DIR) + "/golden/data/" + name + ".exr"; }

class GoldenTest : public test::GpuTest {};

// The paper scene's camera (eye (1.6, 1.1, 2.2), target (0, 0.3, 0), yfov 40) looking at
// rooitou_park_1k.hdr: what the scene's background will be.
constexpr GoldenThresholds kBackgroundThresholds{1e-5, 0.02};

ImageF render_background(vk::Context& context, float rotation_deg) {
  FrameRenderer renderer(context);
  renderer.set_environment(load_environment_map(test::scene_file("rooitou_park_1k.hdr")));
  FrameSettings s;
  s.width = 128;
  s.height = 96;
  s.env_rotation_deg = rotation_deg;
  return *renderer.render(s).radiance;
}

TEST_F(GoldenTest, EnvironmentBackgroundPaperCamera) {
  ImageF background = render_background(*context, 0.0f);
  // Thresholds: lavapipe is bit-identical run to run; a GPU's atan/acos differ in the last bits,
  // which moves bilinear weights by ~1e-4 of a texel, far below these bounds, while a texel or
  // convention error (a shift by one texel, a mirrored u) exceeds them by orders of magnitude.
  GoldenResult g = compare_with_golden(background, golden_path("env_background_paper"), SGB_TEST_OUTPUT_DIR,
                                       "EnvironmentBackgroundPaperCamera", kBackgroundThresholds);
  EXPECT_TRUE(g.passed) << g.message;
}

// The thresholds are tight enough to matter: the environment turned by one texel
// (360 / 1024 degrees) must fail against the same golden.
TEST_F(GoldenTest, OneTexelRotationFailsTheBackgroundGolden) {
  if (std::getenv("SGB_UPDATE_GOLDENS")) GTEST_SKIP() << "golden update run";
  ImageF shifted = render_background(*context, 360.0f / 1024.0f);
  GoldenResult g = compare_with_golden(shifted, golden_path("env_background_paper"), SGB_TEST_OUTPUT_DIR,
                                       "OneTexelRotationFailsTheBackgroundGolden", kBackgroundThresholds);
  EXPECT_FALSE(g.passed) << "a one-texel rotation passed: " << g.message;
  EXPECT_GT(g.metrics.total.max_abs, kBackgroundThresholds.max_abs);
}

// G-buffer goldens: the shipped bunny and Cornell box manifests (camera from the glTF file for the
// Cornell box, framed from the bounds for the bunny) at 96x96, as two 4-channel images each:
// shading normal + view depth, and albedo + coverage.
struct GBufferImages {
  ImageF normal_depth, albedo_coverage;
};

GBufferImages render_gbuffer(vk::Context& context, const std::string& manifest_name, float camera_shift_px = 0.0f) {
  const SceneManifest m = load_scene(test::scene_file(manifest_name));
  const Scene scene = load_gltf(m.gltf_path);
  FrameRenderer renderer(context);
  renderer.set_environment(load_environment_map(m.environment_path));
  renderer.set_scene(scene);
  FrameSettings s;
  s.width = 96;
  s.height = 96;
  s.camera = resolve_camera(m, &scene);
  if (camera_shift_px != 0.0f) {
    // Move eye and target sideways by `camera_shift_px` pixels at the target's distance.
    const CameraFrame f = camera_frame(s.camera);
    const float pixel = 2.0f * f.tan_half_fov * glm::length(s.camera.target - s.camera.eye) / float(s.height);
    s.camera.eye += camera_shift_px * pixel * f.right;
    s.camera.target += camera_shift_px * pixel * f.right;
  }
  s.read_aovs = true;
  const FrameResult r = renderer.render(s);
  const auto ch = aov_channel;
  GBufferImages out{ImageF(96, 96, 4), ImageF(96, 96, 4)};
  const uint32_t nd[4] = {ch("N.X"), ch("N.Y"), ch("N.Z"), ch("Z")};
  const uint32_t ac[3] = {ch("albedo.R"), ch("albedo.G"), ch("albedo.B")};
  for (uint32_t y = 0; y < 96; ++y)
    for (uint32_t x = 0; x < 96; ++x) {
      for (uint32_t c = 0; c < 4; ++c) out.normal_depth.at(x, y, c) = r.aovs->at(x, y, nd[c]);
      for (uint32_t c = 0; c < 3; ++c) out.albedo_coverage.at(x, y, c) = r.aovs->at(x, y, ac[c]);
      out.albedo_coverage.at(x, y, 3) = r.aovs->at(x, y, ch("triangle_id")) >= 0.0f ? 1.0f : 0.0f;
    }
  return out;
}

// Thresholds: lavapipe traces bit-identically run to run, so the bounds only absorb last-bit
// differences (normals and depths to ~1e-6). They do not absorb a silhouette pixel whose ray
// grazes an edge and flips between hit and miss: one such pixel costs ~0.02 of relMSE (depth 3
// against 0, with relMSE's epsilon 0.01), so on a GPU with other rounding this test may need its own
// goldens. A camera off by half a pixel costs 0.67 (checked below).
constexpr GoldenThresholds kGBufferThresholds{1e-5, 1e-3};

void expect_gbuffer_goldens(vk::Context& context, const std::string& manifest, const std::string& name) {
  const GBufferImages g = render_gbuffer(context, manifest);
  GoldenResult a = compare_with_golden(g.normal_depth, golden_path("gbuffer_" + name + "_normal_depth"), SGB_TEST_OUTPUT_DIR,
                                       "GBuffer_" + name + "_normal_depth", kGBufferThresholds);
  EXPECT_TRUE(a.passed) << a.message;
  GoldenResult b = compare_with_golden(g.albedo_coverage, golden_path("gbuffer_" + name + "_albedo"), SGB_TEST_OUTPUT_DIR,
                                       "GBuffer_" + name + "_albedo", kGBufferThresholds);
  EXPECT_TRUE(b.passed) << b.message;
}

TEST_F(GoldenTest, GBufferBunny) { expect_gbuffer_goldens(*context, "bunny.json", "bunny"); }
TEST_F(GoldenTest, GBufferCornellBox) { expect_gbuffer_goldens(*context, "cornell.json", "cornell"); }

// Half a pixel of camera movement must fail the bunny's normal/depth golden.
TEST_F(GoldenTest, HalfPixelCameraShiftFailsTheGBufferGolden) {
  if (std::getenv("SGB_UPDATE_GOLDENS")) GTEST_SKIP() << "golden update run";
  const GBufferImages g = render_gbuffer(*context, "bunny.json", 0.5f);
  GoldenResult r = compare_with_golden(g.normal_depth, golden_path("gbuffer_bunny_normal_depth"), SGB_TEST_OUTPUT_DIR,
                                       "HalfPixelCameraShiftFailsTheGBufferGolden", kGBufferThresholds);
  EXPECT_FALSE(r.passed) << "a half-pixel camera shift passed: " << r.message;
  std::printf("half-pixel shift: relMSE %.3g against the threshold %.3g\n", r.metrics.total.rel_mse,
              kGBufferThresholds.max_rel_mse);
}

// SG direct light (issue 6): bunny_low under its manifest's map and the paper scene under
// rooitou_park_1k.hdr (the sun), surfaces only (background black), 128x128 (96 high for the paper scene's aspect), K = 16 lobes,
// accurate cosine, shadows from a small bake (R = 32: 1,024 directions per vertex, the visibility
// at R_v = 32, N_V = 32) kept in the test-output folder so that the tests of one run bake once.
struct DirectGolden {
  ImageF image;
  ImageF unshadowed;
};

DirectGolden render_direct(vk::Context& context, const std::string& manifest_name, uint32_t width, uint32_t height,
                           float rotation_deg = 0.0f, Shading shading = Shading::Direct,
                           Antialiasing aa = Antialiasing::Off, uint32_t denoise_iterations = 0) {
  const SceneManifest m = load_scene(test::scene_file(manifest_name));
  const Scene scene = load_gltf(m.gltf_path);
  const EnvironmentMap env = load_environment_map(m.environment_path);
  bake::BakeSettings bs;
  bs.maps.resolution = 32;
  bs.terms = 4;
  const bake::BakeCache cache(std::string(SGB_TEST_OUTPUT_DIR) + "/golden-bake-cache");
  const bake::BakeOutputs baked = bake::load_or_bake(cache, scene, nullptr, bake::resolve_settings(scene, bs));
  EnvFitSettings fit;
  fit.lobes = 16;
  const EnvFit lobes = EnvFitCache(std::string(SGB_TEST_OUTPUT_DIR) + "/golden-env-cache").load_or_fit(env, fit);
  FrameRenderer renderer(context);
  renderer.set_environment(env);
  renderer.set_scene(scene);
  renderer.set_light_lobes(gpu_light_lobes(lobes.lobes));
  renderer.set_visibility(baked.visibility.resolution, baked.visibility.terms, baked.visibility.mean,
                          baked.visibility.eigenvectors, baked.visibility.coefficients);
  renderer.set_distance_maps(baked.parameters.map_resolution, baked.terms, baked.parameters.distance_scale, baked.mean,
                             baked.eigenvectors, baked.coefficients);
  FrameSettings s;
  s.width = width;
  s.height = height;
  s.camera = resolve_camera(m, &scene);
  s.env_rotation_deg = m.env_rotation_deg + rotation_deg;
  s.env_intensity = m.env_intensity;
  s.shading = shading;
  s.aa = aa;
  s.pixel_samples = 4;
  s.denoise_iterations = denoise_iterations;
  s.denoise_luminance = false;
  s.read_aovs = true;
  // Surfaces only (the background has its own golden above): so that a change of the lobes
  // cannot hide behind the background's.
  const auto surfaces = [&](const FrameResult& r) {
    ImageF img = *r.radiance;
    const uint32_t id = aov_channel("triangle_id");
    for (uint32_t y = 0; y < height; ++y)
      for (uint32_t x = 0; x < width; ++x)
        if (r.aovs->at(x, y, id) < 0.0f)
          for (uint32_t c = 0; c < img.channels; ++c) img.at(x, y, c) = 0.0f;
    return img;
  };
  DirectGolden out;
  out.image = surfaces(renderer.render(s));
  if (shading == Shading::Direct) {
    s.shadows = false;
    out.unshadowed = surfaces(renderer.render(s));
  } else {  // for indirect: the paper mode (no fallback) in its place
    s.fallback = false;
    out.unshadowed = surfaces(renderer.render(s));
  }
  return out;
}

// Thresholds: lavapipe is bit-identical run to run; a GPU's exp, sin and sqrt differ in the last
// bits and the fit is deterministic on the host, so 1e-4 relMSE leaves room for those, while a
// lost shadow (checked below), a rotated environment or a wrong cosine costs orders of magnitude more.
constexpr GoldenThresholds kDirectThresholds{1e-4, 0.05};

TEST_F(GoldenTest, DirectBunnyLow) {
  const DirectGolden d = render_direct(*context, "bunny.json", 128, 128);
  GoldenResult g = compare_with_golden(d.image, golden_path("direct_bunny_low"), SGB_TEST_OUTPUT_DIR, "DirectBunnyLow",
                                       kDirectThresholds);
  EXPECT_TRUE(g.passed) << g.message;
}

TEST_F(GoldenTest, DirectPaperScene) {
  const DirectGolden d = render_direct(*context, "paper.json", 128, 96);
  GoldenResult g = compare_with_golden(d.image, golden_path("direct_paper"), SGB_TEST_OUTPUT_DIR, "DirectPaperScene",
                                       kDirectThresholds);
  EXPECT_TRUE(g.passed) << g.message;
  if (std::getenv("SGB_UPDATE_GOLDENS")) return;
  // The same frame without the bake's shadows, and with the sun turned by 10 degrees, must fail.
  GoldenResult lit = compare_with_golden(d.unshadowed, golden_path("direct_paper"), SGB_TEST_OUTPUT_DIR,
                                         "DirectPaperSceneUnshadowed", kDirectThresholds);
  EXPECT_FALSE(lit.passed) << "the paper scene without shadows passed its golden: " << lit.message;
  const DirectGolden turned = render_direct(*context, "paper.json", 128, 96, 10.0f);
  GoldenResult rot = compare_with_golden(turned.image, golden_path("direct_paper"), SGB_TEST_OUTPUT_DIR,
                                         "DirectPaperSceneTurned", kDirectThresholds);
  EXPECT_FALSE(rot.passed) << "the paper scene with the environment turned 10 degrees passed: " << rot.message;
}

// Direct + indirect (issue 7): the paper scene, N_s 16 with the fallback, from the
// same small bake (N_D 4). The sample sequence is fixed, so lavapipe repeats it bit for bit; the
// paper mode (no fallback) must fail it (it drops 12-14% of the samples).
TEST_F(GoldenTest, CombinedPaperScene) {
  const DirectGolden d = render_direct(*context, "paper.json", 128, 96, 0.0f, Shading::Combined);
  GoldenResult g = compare_with_golden(d.image, golden_path("combined_paper"), SGB_TEST_OUTPUT_DIR, "CombinedPaperScene",
                                       kDirectThresholds);
  EXPECT_TRUE(g.passed) << g.message;
  if (std::getenv("SGB_UPDATE_GOLDENS")) return;
  GoldenResult paper = compare_with_golden(d.unshadowed, golden_path("combined_paper"), SGB_TEST_OUTPUT_DIR,
                                           "CombinedPaperScenePaperMode", kDirectThresholds);
  EXPECT_FALSE(paper.passed) << "the paper mode passed the fallback's golden: " << paper.message;
}

// Antialiased and denoised (issues 24 and 25): the frame `render` makes by default, adaptive S 4
// (sub-samples where aa-classify finds edges, a box filter) and the indirect light filtered (2
// a-trous iterations, geometry weights), direct + indirect as above. The same frame without
// either (the golden above) must fail it: the edges, shadow boundaries and the indirect noise
// differ by far more than the threshold.
TEST_F(GoldenTest, CombinedPaperSceneAntialiased) {
  const DirectGolden d =
      render_direct(*context, "paper.json", 128, 96, 0.0f, Shading::Combined, Antialiasing::Adaptive, 2);
  GoldenResult g = compare_with_golden(d.image, golden_path("combined_paper_aa"), SGB_TEST_OUTPUT_DIR,
                                       "CombinedPaperSceneAntialiased", kDirectThresholds);
  EXPECT_TRUE(g.passed) << g.message;
  if (std::getenv("SGB_UPDATE_GOLDENS")) return;
  const DirectGolden off = render_direct(*context, "paper.json", 128, 96, 0.0f, Shading::Combined);
  GoldenResult aliased = compare_with_golden(off.image, golden_path("combined_paper_aa"), SGB_TEST_OUTPUT_DIR,
                                             "CombinedPaperSceneNotAntialiased", kDirectThresholds);
  EXPECT_FALSE(aliased.passed) << "the frame without antialiasing passed the antialiased golden: " << aliased.message;
  const DirectGolden noisy = render_direct(*context, "paper.json", 128, 96, 0.0f, Shading::Combined, Antialiasing::Adaptive);
  GoldenResult unfiltered = compare_with_golden(noisy.image, golden_path("combined_paper_aa"), SGB_TEST_OUTPUT_DIR,
                                                "CombinedPaperSceneNotDenoised", kDirectThresholds);
  EXPECT_FALSE(unfiltered.passed) << "the frame without the denoiser passed the default's golden: " << unfiltered.message;
}

// The bunny on a green floor (scenes/bunny_floor.json, made by tools/scripts/make_bunny_floor.py),
// direct + indirect as above: the floor's green must reach the bunny. Pixels that show the bunny
// and their height come from a G-buffer frame with the same camera (no bake, no lighting).
struct MeshPixels {
  std::vector<char> shows;      // per pixel: the mesh is hit there
  std::vector<float> height_y;  // per pixel: the hit's world-space y
  uint32_t count = 0;
};

MeshPixels mesh_pixels(vk::Context& context, const std::string& manifest_name, const std::string& mesh_name,
                       uint32_t width, uint32_t height) {
  const SceneManifest m = load_scene(test::scene_file(manifest_name));
  const Scene scene = load_gltf(m.gltf_path);
  const MeshRange* mesh = nullptr;
  for (const MeshRange& r : scene.meshes)
    if (r.name.find(mesh_name) != std::string::npos) mesh = &r;
  MeshPixels out;
  if (!mesh) {
    ADD_FAILURE() << m.gltf_path << " has no mesh named like '" << mesh_name << "'";
    return out;
  }
  FrameRenderer renderer(context);
  renderer.set_environment(load_environment_map(m.environment_path));
  renderer.set_scene(scene);
  FrameSettings s;
  s.width = width;
  s.height = height;
  s.camera = resolve_camera(m, &scene);
  s.read_aovs = true;
  const FrameResult r = renderer.render(s);
  out.shows.assign(size_t(width) * height, 0);
  out.height_y.assign(size_t(width) * height, 0.0f);
  for (uint32_t y = 0; y < height; ++y)
    for (uint32_t x = 0; x < width; ++x) {
      const float id = r.aovs->at(x, y, aov_channel("triangle_id"));
      const bool hit = id >= float(mesh->first_triangle) && id < float(mesh->first_triangle + mesh->triangle_count);
      out.shows[size_t(y) * width + x] = hit;
      out.height_y[size_t(y) * width + x] = r.aovs->at(x, y, aov_channel("P.Y"));
      out.count += hit;
    }
  return out;
}

// Mean G over mean R of the pixels that show the mesh with world y in [y_lo, y_hi).
double green_over_red(const ImageF& image, const MeshPixels& mesh, float y_lo = -1e30f, float y_hi = 1e30f) {
  double r = 0.0, g = 0.0;
  for (uint32_t y = 0; y < image.height; ++y)
    for (uint32_t x = 0; x < image.width; ++x) {
      const size_t i = size_t(y) * image.width + x;
      if (!mesh.shows[i] || mesh.height_y[i] < y_lo || mesh.height_y[i] >= y_hi) continue;
      r += image.at(x, y, 0);
      g += image.at(x, y, 1);
    }
  return r > 0.0 ? g / r : 0.0;
}

TEST_F(GoldenTest, CombinedBunnyFloor) {
  const DirectGolden d = render_direct(*context, "bunny_floor.json", 128, 128, 0.0f, Shading::Combined);
  GoldenResult g = compare_with_golden(d.image, golden_path("combined_bunny_floor"), SGB_TEST_OUTPUT_DIR, "CombinedBunnyFloor",
                                       kDirectThresholds);
  EXPECT_TRUE(g.passed) << g.message;
  if (std::getenv("SGB_UPDATE_GOLDENS")) return;
  // Without the indirect light the frame must fail the golden, and the bunny (white, 0.8) must
  // lose the green that the floor (0.1, 0.6, 0.1) throws on it, most of all low down.
  const DirectGolden direct = render_direct(*context, "bunny_floor.json", 128, 128, 0.0f, Shading::Direct);
  GoldenResult lost = compare_with_golden(direct.image, golden_path("combined_bunny_floor"), SGB_TEST_OUTPUT_DIR,
                                          "CombinedBunnyFloorDirectOnly", kDirectThresholds);
  EXPECT_FALSE(lost.passed) << "the bunny on the floor passed the combined golden without indirect light: " << lost.message;
  std::printf("direct only against the combined golden: relMSE %.3g (threshold %.3g)\n", lost.metrics.total.rel_mse,
              kDirectThresholds.max_rel_mse);
  const MeshPixels bunny = mesh_pixels(*context, "bunny_floor.json", "bunny_low", 128, 128);
  ASSERT_GT(bunny.count, 1000u) << "the camera should show the bunny";
  const double gr_direct = green_over_red(direct.image, bunny), gr_combined = green_over_red(d.image, bunny);
  const double low_direct = green_over_red(direct.image, bunny, -1e30f, 0.25f);
  const double low_combined = green_over_red(d.image, bunny, -1e30f, 0.25f);
  std::printf("bunny G/R over %u pixels: direct %.4f, combined %.4f; below y = 0.25: direct %.4f, combined %.4f\n",
              bunny.count, gr_direct, gr_combined, low_direct, low_combined);
  EXPECT_GT(gr_combined, 1.02 * gr_direct) << "the floor's green does not reach the bunny";
  EXPECT_GT(low_combined / low_direct, gr_combined / gr_direct) << "the bunny is not greenest near the floor";
}

}  // namespace
}  // namespace sgb
