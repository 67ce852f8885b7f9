// Antialiasing (issue 24): the stacked sub-samples are the frames at their sub-pixel offsets, a
// straight edge's pixels converge to their covered share, adaptive antialiasing spends S samples
// on the tiles with edges and one elsewhere (and there gives the uniform mode's pixels bit for
// bit), a half-pixel camera shift moves an unfiltered image far more than a filtered one, and
// accumulated stills are deterministic.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>

#include "bake/bake_service.h"
#include "core/pixel_samples.h"
#include "frame/frame.h"
#include "gpu/gpu_test_support.h"
#include "image/environment_map.h"
#include "scene/scene.h"
#include "scene/manifest.h"
#include "support/floor_and_wall.h"
#include "support/frame_fixtures.h"

namespace sgb {
namespace {

class AntialiasTest : public test::GpuTest {};

using test::constant_sky;
using test::set_sun_and_sky;

double mean_abs_difference(const ImageF& a, const ImageF& b) {
  double sum = 0.0;
  size_t n = 0;
  for (size_t p = 0; p < size_t(a.width) * a.height; ++p)
    for (uint32_t c = 0; c < 3; ++c, ++n) sum += std::abs(double(a.texels[p * a.channels + c]) - b.texels[p * b.channels + c]);
  return sum / double(n);
}

// A quad whose left edge (x = x_edge, at depth 3 in front of the camera) runs down the image:
// each pixel's covered share is known, and in G-buffer mode a pixel's radiance is the sky's
// times its uncovered share.
TEST_F(AntialiasTest, AnEdgesPixelsConvergeToTheirCoveredShare) {
  Scene scene;
  scene.source = "edge";
  add_quad_grid(scene, {0.0f, -3.0f, 0.0f}, {4.0f, 0.0f, 0.0f}, {0.0f, 6.0f, 0.0f}, 2, 0);
  const uint32_t w = 32, h = 24;
  const float tan_half = std::tan(20.0f * std::numbers::pi_v<float> / 180.0f), aspect = float(w) / float(h);
  // Continuous pixel coordinate u_edge = 16.3: column 16 is 70% covered.
  const float u_edge = 16.3f;
  const float x_edge = ((u_edge / float(w)) * 2.0f - 1.0f) * 3.0f * tan_half * aspect;
  for (glm::vec3& p : scene.positions) p.x += x_edge;
  scene.materials = {Material{}};
  scene.bounds_min = glm::vec3(x_edge, -3.0f, 0.0f);
  scene.bounds_max = glm::vec3(x_edge + 4.0f, 3.0f, 0.0f);

  FrameRenderer r(*context);
  r.set_environment(constant_sky(0.5f));
  r.set_scene(scene);
  FrameSettings s;
  s.width = w;
  s.height = h;
  s.camera = Camera{{0.0f, 0.0f, 3.0f}, {0.0f, 0.0f, 0.0f}, {0.0f, 1.0f, 0.0f}, 40.0f};
  s.read_aa_samples = true;
  const FrameResult off = r.render(s);
  s.aa = Antialiasing::Uniform;
  s.pixel_samples = 16;
  const FrameResult uniform = r.render(s);
  s.aa = Antialiasing::Adaptive;
  const FrameResult adaptive = r.render(s);
  ASSERT_TRUE(off.radiance && uniform.radiance && adaptive.radiance && adaptive.aa_samples);
  // The base samples' columns: x + 0.5 + o hits from column `first_hit` on. It and the column
  // before differ, so their pixels get S (and no other pixel: a pixel is classified, not its tile).
  const float o = base_pixel_offset(s).x;
  const int first_hit = int(std::ceil(u_edge - 0.5f - o));

  for (uint32_t y = 0; y < h; ++y)
    for (uint32_t x = 0; x < w; ++x) {
      const float covered = std::clamp(float(x) + 1.0f - u_edge, 0.0f, 1.0f);
      const float expected = 0.5f * (1.0f - covered);
      // Pixel centres: all or nothing. 16 stratified sub-samples: within two strata of the share.
      EXPECT_NEAR(off.radiance->at(x, y, 0), x + 0.5f < u_edge ? 0.5f : 0.0f, 1e-6f) << x << ", " << y;
      EXPECT_NEAR(uniform.radiance->at(x, y, 0), expected, 0.5f * 2.0f / 16.0f) << x << ", " << y;
      EXPECT_EQ(uniform.radiance->at(x, y, 0), adaptive.radiance->at(x, y, 0)) << x << ", " << y;
      // The edge's two columns get S, the others one sample.
      EXPECT_EQ(adaptive.aa_samples->at(x, y, 0), int(x) == first_hit - 1 || int(x) == first_hit ? 16.0f : 1.0f)
          << x << ", " << y;
      EXPECT_EQ(uniform.aa_samples->at(x, y, 0), 16.0f);
    }
  // The edge column's error against the covered share falls with S.
  double error_off = 0.0, error_aa = 0.0;
  for (uint32_t y = 0; y < h; ++y) {
    error_off += std::abs(off.radiance->at(16, y, 0) - 0.5f * 0.3f);
    error_aa += std::abs(uniform.radiance->at(16, y, 0) - 0.5f * 0.3f);
  }
  EXPECT_LT(error_aa, 0.25 * error_off);
}

// Sub-sample 1 of a frame in the stack (gbuffer-aa, sun-shadow-aa, sg-direct-aa) is the frame
// rendered at that sub-sample's offset: with S = 2 every pixel is the mean of two frames.
TEST_F(AntialiasTest, TheStacksSubSampleIsTheFrameAtItsOffset) {
  const Scene scene = floor_and_wall();
  FrameRenderer r(*context);
  r.set_environment(constant_sky(0.2f));
  r.set_scene(scene);
  set_sun_and_sky(r);
  FrameSettings s;
  s.width = 40;
  s.height = 29;  // not a whole number of tiles: the stack's layers are padded
  s.camera = Camera{{-1.4f, 1.0f, 0.9f}, {0.6f, 0.3f, -0.2f}, {0.0f, 1.0f, 0.0f}, 50.0f};
  s.shading = Shading::Direct;
  s.traced_shadow_sharpness = 1000.0f;
  s.aa = Antialiasing::Uniform;
  s.pixel_samples = 2;
  s.aa_frame = 3;
  const FrameResult aa = r.render(s);
  ASSERT_TRUE(aa.radiance);

  FrameSettings single = s;
  single.aa = Antialiasing::Off;
  single.base_offset = base_pixel_offset(s);
  const FrameResult base = r.render(single);
  // Frame 3's samples are points 6 and 7 (S = 2, frame.h); the base sample is point 6 + (0 + 3) mod 2
  // (both of frame 0's points are as near the centre: the first is taken).
  EXPECT_EQ(*single.base_offset, centred_pixel_sample(7u, 2) - 0.5f);
  single.base_offset = centred_pixel_sample(6u, 2) - 0.5f;
  const FrameResult sub = r.render(single);
  ASSERT_TRUE(base.radiance && sub.radiance);
  double largest = 0.0;
  for (size_t i = 0; i < aa.radiance->texels.size(); ++i) {
    const float expected = (base.radiance->texels[i] + sub.radiance->texels[i]) / 2.0f;
    largest = std::max(largest, double(std::abs(aa.radiance->texels[i] - expected)) / (std::abs(expected) + 1e-3));
  }
  EXPECT_LT(largest, 1e-5) << "the stack's sub-sample is not the frame at its offset";
  // And the two frames differ (the offsets are not the same point).
  EXPECT_GT(mean_abs_difference(*base.radiance, *sub.radiance), 1e-4);
}

// The whole frame in the stack, with the sub-samples' own gathers (and the fallback) or reusing
// the base sample's indirect light: adaptive antialiasing's pixels are the uniform mode's where it
// gave S samples and the base frame's elsewhere, bit for bit; the image's mean stays the
// unantialiased one's (the sub-samples' indirect light is as unbiased as the base's).
TEST_F(AntialiasTest, AdaptiveGivesTheUniformPixelsWhereItSpendsSamples) {
  const Scene scene = floor_and_wall();
  FrameRenderer r(*context);
  r.set_environment(constant_sky(0.2f));
  test::bake_into(r, scene, 16, 16);
  set_sun_and_sky(r);
  for (const uint32_t layer_samples : {0u, 2u}) {
    SCOPED_TRACE(layer_samples ? "the sub-samples gather" : "the sub-samples reuse the base's indirect light");
    FrameSettings s;
    s.width = 48;
    s.height = 36;
    s.camera = Camera{{-1.4f, 1.0f, 0.9f}, {0.6f, 0.3f, -0.2f}, {0.0f, 1.0f, 0.0f}, 50.0f};
    s.shading = Shading::Combined;
    s.samples = 8;
    s.traced_shadow_sharpness = 1000.0f;
    s.read_aa_samples = true;
    s.read_indirect_aovs = true;
    s.pixel_samples = 4;
    s.aa_indirect_samples = layer_samples;
    s.aa = Antialiasing::Uniform;
    const FrameResult uniform = r.render(s);
    s.aa = Antialiasing::Adaptive;
    const FrameResult adaptive = r.render(s);
    s.base_offset = base_pixel_offset(s);  // the base sample where the antialiased frames put it
    s.aa = Antialiasing::Off;
    const FrameResult base = r.render(s);
    ASSERT_TRUE(uniform.radiance && adaptive.radiance && base.radiance && adaptive.aa_samples && adaptive.indirect_aovs);
    uint32_t spent = 0, flat = 0;
    double mean_base = 0.0, mean_uniform = 0.0;
    for (uint32_t y = 0; y < s.height; ++y)
      for (uint32_t x = 0; x < s.width; ++x) {
        const float count = adaptive.aa_samples->at(x, y, 0);
        const ImageF& expected = count == 4.0f ? *uniform.radiance : *base.radiance;
        for (uint32_t c = 0; c < 4; ++c) ASSERT_EQ(adaptive.radiance->at(x, y, c), expected.at(x, y, c)) << x << ", " << y;
        (count == 4.0f ? spent : flat) += 1;
        ASSERT_TRUE(count == 4.0f || count == 1.0f) << count;
        for (uint32_t c = 0; c < 3; ++c) {
          ASSERT_TRUE(std::isfinite(uniform.radiance->at(x, y, c)));
          mean_base += base.radiance->at(x, y, c);
          mean_uniform += uniform.radiance->at(x, y, c);
          // The layers direct (0-2) and indirect (3-5) still add up to the antialiased radiance.
          const ImageF& layers = *adaptive.indirect_aovs;
          EXPECT_NEAR(layers.at(x, y, c) + layers.at(x, y, 3 + c), adaptive.radiance->at(x, y, c),
                      1e-5f * (1.0f + adaptive.radiance->at(x, y, c)));
        }
      }
    EXPECT_GT(spent, 0u) << "no tile was found to need antialiasing";
    EXPECT_GT(flat, 0u) << "every tile got S: nothing was skipped";
    EXPECT_NEAR(mean_uniform / mean_base, 1.0, 0.03);
    // The stack's passes have their own timestamps.
    const auto ran = [&](const char* name) {
      return std::any_of(adaptive.report.passes.begin(), adaptive.report.passes.end(),
                         [&](const graph::PassTiming& t) { return t.name == name; });
    };
    for (const char* name : {"aa-classify", "gbuffer-aa", "sun-shadow-aa", "sg-direct-aa", "aa-accumulate"})
      EXPECT_TRUE(ran(name)) << name;
    for (const char* name : {"indirect-gather-aa", "indirect-fallback-aa", "indirect-resolve-aa"})
      EXPECT_EQ(ran(name), layer_samples > 0) << name;
  }
}

// Moving every sample by half a pixel (to the pixels' corners): a point-sampled image sees other
// surfaces at every silhouette and shadow edge; a box-filtered one integrates the same squares
// with other sub-sample positions and barely changes.
TEST_F(AntialiasTest, AHalfPixelShiftMovesPixelCentresFarMoreThanFilteredPixels) {
  const Scene scene = load_gltf(test::scene_file("paper_scene.glb"));
  FrameRenderer r(*context);
  r.set_environment(constant_sky(0.3f));
  r.set_scene(scene);
  set_sun_and_sky(r);
  FrameSettings s;
  s.width = 64;
  s.height = 48;
  s.camera = resolve_camera(load_scene(test::scene_file("paper.json")), &scene);
  s.shading = Shading::Direct;
  s.traced_shadow_sharpness = 1000.0f;
  const auto radiance = [&](const FrameSettings& fs) { return *r.render(fs).radiance; };
  FrameSettings centre = s, corner = s;
  centre.base_offset = glm::vec2(0.0f);
  corner.base_offset = glm::vec2(0.5f);
  const double point_change = mean_abs_difference(radiance(centre), radiance(corner));
  FrameSettings filtered = s, moved = s;
  filtered.aa = moved.aa = Antialiasing::Uniform;
  filtered.pixel_samples = moved.pixel_samples = 16;
  moved.aa_frame = 1;  // the next block of the pattern: every sub-pixel position elsewhere in the same squares
  const double filtered_change = mean_abs_difference(radiance(filtered), radiance(moved));
  std::printf("half-pixel shift: pixel centres %.5f, filtered %.5f\n", point_change, filtered_change);
  EXPECT_LT(filtered_change, 0.3 * point_change) << "pixel centres " << point_change << ", filtered " << filtered_change;
}

// Progressive stills: the same settings give the same accumulation bit for bit; more frames
// change it and give a finite, non-negative variance estimate that falls with the frame count.
TEST_F(AntialiasTest, AccumulationIsDeterministicAndItsVarianceFalls) {
  const Scene scene = floor_and_wall();
  FrameRenderer r(*context);
  r.set_environment(constant_sky(0.2f));
  r.set_scene(scene);
  set_sun_and_sky(r);
  FrameSettings s;
  s.width = 32;
  s.height = 24;
  s.camera = Camera{{-1.4f, 1.0f, 0.9f}, {0.6f, 0.3f, -0.2f}, {0.0f, 1.0f, 0.0f}, 50.0f};
  s.shading = Shading::Direct;
  s.traced_shadow_sharpness = 1000.0f;
  s.aa = Antialiasing::Adaptive;
  s.read_aa_samples = true;
  const AccumulatedFrame a = render_accumulated(r, s, 4);
  const AccumulatedFrame b = render_accumulated(r, s, 4);
  const AccumulatedFrame more = render_accumulated(r, s, 16);
  EXPECT_EQ(a.frames, 4u);
  EXPECT_EQ(a.radiance.texels, b.radiance.texels);
  EXPECT_EQ(a.variance.texels, b.variance.texels);
  EXPECT_NE(a.radiance.texels, more.radiance.texels);
  double var4 = 0.0, var16 = 0.0;
  for (size_t i = 0; i < a.variance.texels.size(); ++i) {
    ASSERT_TRUE(std::isfinite(a.variance.texels[i]) && a.variance.texels[i] >= 0.0f);
    var4 += a.variance.texels[i];
    var16 += more.variance.texels[i];
  }
  EXPECT_GT(var4, 0.0);
  EXPECT_LT(var16, 0.6 * var4);
  ASSERT_TRUE(a.aa_samples);
  EXPECT_GE(*std::min_element(a.aa_samples->texels.begin(), a.aa_samples->texels.end()), 4.0f);
  EXPECT_THROW(render_accumulated(r, s, 0), InputError);
}

}  // namespace
}  // namespace sgb
