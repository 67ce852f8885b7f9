// The indirect light's denoiser (issue 25 item 4): on a white floor beside a red wall, lit by a
// sun and a sky, the filtered N_s 8 indirect light is much closer to the converged (N_s 512)
// indirect light of the same method than the unfiltered one, keeps its mean, leaves the direct
// light and the background alone, and bad settings are named.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "bake/bake_service.h"
#include "core/error.h"
#include "frame/frame.h"
#include "gpu/gpu_test_support.h"
#include "image/environment_map.h"
#include "scene/scene.h"
#include "support/floor_and_wall.h"
#include "support/frame_fixtures.h"

namespace sgb {
namespace {

class DenoiseTest : public test::GpuTest {};

struct Layers {
  double rel_mse = 0.0;  // of the indirect layer against the converged one, on geometry
  double mean_ratio = 0.0;
};

// The indirect layer (channels 3-5 of the indirect AOVs) against `truth`'s, where `gbuffer` shows geometry.
Layers compare_indirect(const FrameResult& test, const FrameResult& truth) {
  const ImageF &a = *test.indirect_aovs, &b = *truth.indirect_aovs;
  const uint32_t id = aov_channel("triangle_id");
  double se = 0.0, norm = 0.0, sum_a = 0.0, sum_b = 0.0;
  for (uint32_t y = 0; y < a.height; ++y)
    for (uint32_t x = 0; x < a.width; ++x) {
      if (truth.aovs->at(x, y, id) < 0.0f) continue;
      for (uint32_t c = 3; c < 6; ++c) {
        const double d = double(a.at(x, y, c)) - b.at(x, y, c);
        se += d * d / (double(b.at(x, y, c)) * b.at(x, y, c) + 1e-4);
        norm += 1.0;
        sum_a += a.at(x, y, c);
        sum_b += b.at(x, y, c);
      }
    }
  return {se / norm, sum_a / sum_b};
}

TEST_F(DenoiseTest, FilteredIndirectLightIsNearerTheConvergedOneAndKeepsItsMean) {
  const Scene scene = floor_and_wall();
  FrameRenderer r(*context);
  r.set_environment(test::constant_sky(0.2f));
  test::bake_into(r, scene, 16, 16);
  test::set_sun_and_sky(r);
  FrameSettings s;
  s.width = 64;
  s.height = 48;
  s.camera = Camera{{-1.4f, 1.0f, 0.9f}, {0.6f, 0.3f, -0.2f}, {0.0f, 1.0f, 0.0f}, 50.0f};
  s.shading = Shading::Combined;
  s.traced_shadow_sharpness = 1000.0f;
  s.read_aovs = true;
  s.read_indirect_aovs = true;
  s.samples = 512;
  const FrameResult truth = r.render(s);
  s.samples = 8;
  const FrameResult noisy = r.render(s);
  ASSERT_TRUE(truth.indirect_aovs && noisy.indirect_aovs && truth.aovs);
  const Layers before = compare_indirect(noisy, truth);
  EXPECT_GT(before.rel_mse, 1e-3) << "N_s 8 should be visibly noisy here";
  for (const bool luminance : {false, true}) {
    SCOPED_TRACE(luminance ? "luminance weights" : "geometry weights");
    s.denoise_iterations = 3;
    s.denoise_luminance = luminance;
    const FrameResult filtered = r.render(s);
    ASSERT_TRUE(filtered.indirect_aovs && filtered.radiance);
    const Layers after = compare_indirect(filtered, truth);
    EXPECT_LT(after.rel_mse, 0.4 * before.rel_mse) << "before " << before.rel_mse << ", after " << after.rel_mse;
    EXPECT_NEAR(after.mean_ratio, 1.0, 0.03);
    const ImageF &f = *filtered.indirect_aovs, &n = *noisy.indirect_aovs;
    const uint32_t id = aov_channel("triangle_id");
    for (uint32_t y = 0; y < s.height; ++y)
      for (uint32_t x = 0; x < s.width; ++x) {
        for (uint32_t c = 0; c < 3; ++c) {
          ASSERT_EQ(f.at(x, y, c), n.at(x, y, c)) << "the direct light changed at " << x << ", " << y;
          ASSERT_TRUE(std::isfinite(f.at(x, y, 3 + c)));
          EXPECT_NEAR(f.at(x, y, c) + f.at(x, y, 3 + c), filtered.radiance->at(x, y, c),
                      1e-5f * (1.0f + filtered.radiance->at(x, y, c)));
        }
        if (truth.aovs->at(x, y, id) < 0.0f)
          for (uint32_t c = 0; c < 4; ++c)
            ASSERT_EQ(filtered.radiance->at(x, y, c), noisy.radiance->at(x, y, c)) << "the background changed";
      }
    const bool timed = std::any_of(filtered.report.passes.begin(), filtered.report.passes.end(),
                                   [](const graph::PassTiming& t) { return t.name == "indirect-denoise-3"; });
    EXPECT_TRUE(timed) << "each iteration has its own timestamp";
  }
  // In an accumulation only the first denoise_frames frames are filtered: 2 frames with
  // denoise_frames 1 are the mean of frame 0 filtered and frame 1 not.
  s.denoise_iterations = 2;
  s.denoise_luminance = false;
  s.denoise_frames = 1;
  s.read_aovs = s.read_indirect_aovs = false;
  const AccumulatedFrame acc = render_accumulated(r, s, 2);
  FrameSettings f0 = s, f1 = s;
  f0.jitter = f1.jitter = true;
  f1.aa_frame = s.aa_frame + 1;
  f1.seed = s.seed + 1;
  f1.denoise_iterations = 0;
  const FrameResult a = r.render(f0), b = r.render(f1);
  f1.denoise_iterations = 2;
  const FrameResult b_filtered = r.render(f1);
  for (size_t i = 0; i < acc.radiance.texels.size(); ++i)
    ASSERT_EQ(acc.radiance.texels[i], float((double(a.radiance->texels[i]) + double(b.radiance->texels[i])) / 2.0)) << i;
  EXPECT_NE(b.radiance->texels, b_filtered.radiance->texels);
  s.denoise_iterations = 7;
  EXPECT_THROW(r.render(s), InputError);
}

}  // namespace
}  // namespace sgb
