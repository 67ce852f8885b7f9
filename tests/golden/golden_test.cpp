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

}  // namespace
}  // namespace sgb
