// Golden images: small renders on the device compared with EXRs in tests/golden/data by relMSE
// and max-abs thresholds chosen per test. On failure the actual and diff images are written to
// <build>/test-output and named in the failure. Goldens are rewritten only with
// SGB_UPDATE_GOLDENS=1 (then look at the new image before committing it).
#include <gtest/gtest.h>

#include <cstdlib>

#include "frame/frame.h"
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

}  // namespace
}  // namespace sgb
