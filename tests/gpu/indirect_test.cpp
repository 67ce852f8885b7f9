// The indirect gather (issue 7) on a small synthetic scene: a white floor beside a red (or gold
// metal) wall under a sun-like lobe. The floor next to the wall must turn red; paper mode (no
// fallback) only drops samples, so it is never brighter than the fallback, pixel by pixel; the
// BVH-traced variant and the exact variant agree with the fast one on average; background pixels
// gather nothing.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "bake/bake_service.h"
#include "frame/frame.h"
#include "passes/screen_tiles.h"
#include "gpu/gpu_test_support.h"
#include "support/floor_and_wall.h"
#include "support/frame_fixtures.h"

namespace sgb {
namespace {

class IndirectTest : public test::GpuTest {};

bool ran_pass(const FrameResult& f, const std::string& name) {
  return std::any_of(f.report.passes.begin(), f.report.passes.end(), [&](const graph::PassTiming& t) { return t.name == name; });
}

// Bakes the scene (maps at `resolution`, `terms` PCA terms) into the renderer, under a black
// environment and one sun-like lobe from the -x side, 50 degrees up (it lights the wall's face and
// the floor).
void prepare(FrameRenderer& r, const Scene& scene, uint32_t resolution, uint32_t terms) {
  r.set_environment(test::constant_sky(0.0f));
  test::bake_into(r, scene, resolution, terms);
  const gpu::SgLightLobe sun = test::sun_lobe();
  r.set_light_lobes(std::span(&sun, 1));
}

// The screen tiles (passes/screen_tiles.h): sun-shadow, sg-direct and the gather shade only the
// tiles the geometry may cover and give the others the background's outputs. The image and the
// AOVs must be those of shading every tile, to the bit, in paper mode and with the fallback.
TEST_F(IndirectTest, ScreenTilesChangeNoPixel) {
  const Scene scene = floor_and_wall();
  FrameRenderer r(*context);
  prepare(r, scene, 16, 16);
  r.set_environment(test::constant_sky(0.5f));  // not black, so that the background's outputs are seen

  FrameSettings s;
  s.width = 64;
  s.height = 48;
  // Level with the wall's upper part: the top third of the frame is sky.
  s.camera = Camera{{-1.6f, 0.9f, 0.0f}, {0.3f, 0.9f, 0.0f}, {0.0f, 1.0f, 0.0f}, 50.0f};
  s.shading = Shading::Combined;
  s.samples = 16;
  s.read_aovs = true;
  s.read_indirect_aovs = true;
  s.traced_shadow_sharpness = 1000.0f;  // the sun (3000) traced: sun-shadow runs too
  const glm::uvec4 rect = passes::geometry_tile_rect(s.camera, s.width, s.height, r.geometry_boxes());
  ASSERT_LT((rect.z - rect.x) * (rect.w - rect.y), 8u * 6u) << "every tile has geometry: the check would see no background tile";
  for (const bool fallback : {false, true}) {
    s.fallback = fallback;
    s.screen_tiles = true;
    const FrameResult tiled = r.render(s);
    s.screen_tiles = false;
    const FrameResult whole = r.render(s);
    ASSERT_TRUE(tiled.radiance && whole.radiance && tiled.indirect_aovs && whole.indirect_aovs);
    EXPECT_EQ(tiled.radiance->texels, whole.radiance->texels) << "fallback " << fallback;
    EXPECT_EQ(tiled.indirect_aovs->texels, whole.indirect_aovs->texels) << "fallback " << fallback;
    EXPECT_TRUE(ran_pass(tiled, "sun-shadow"));
  }
}

TEST_F(IndirectTest, FloorBesideARedWallTurnsRed) {
  const Scene scene = floor_and_wall();
  FrameRenderer r(*context);
  prepare(r, scene, 16, 16);

  FrameSettings s;
  s.width = s.height = 48;
  s.camera = Camera{{-1.6f, 1.2f, 0.0f}, {0.3f, 0.2f, 0.0f}, {0.0f, 1.0f, 0.0f}, 50.0f};
  s.shading = Shading::Indirect;
  s.samples = 64;
  s.read_aovs = true;
  const FrameResult with = r.render(s);
  s.fallback = false;
  const FrameResult paper = r.render(s);
  s.fallback = true;
  s.trace_all = true;
  const FrameResult traced = r.render(s);
  s.trace_all = false;
  s.exact_interpolation = true;
  const FrameResult exact = r.render(s);

  const uint32_t mat = aov_channel("material_id"), px = aov_channel("P.X");
  double red = 0.0, green = 0.0, sum_maps = 0.0, sum_traced = 0.0, sum_exact = 0.0;
  uint32_t near_wall = 0;
  for (uint32_t y = 0; y < s.height; ++y)
    for (uint32_t x = 0; x < s.width; ++x) {
      const float m = with.aovs->at(x, y, mat);
      for (uint32_t c = 0; c < 3; ++c) {
        ASSERT_TRUE(std::isfinite(with.radiance->at(x, y, c)));
        // Paper mode drops samples, it never adds any: at most the fallback's, pixel by pixel.
        EXPECT_LE(paper.radiance->at(x, y, c), with.radiance->at(x, y, c) + 1e-6f) << x << "," << y;
        if (m < 0.0f) {
          EXPECT_EQ(with.radiance->at(x, y, c), 0.0f) << "background gathered light";
        }
      }
      // Floor pixels within 0.4 of the wall.
      if (m == 0.0f && with.aovs->at(x, y, px) > 0.2f) {
        ++near_wall;
        red += with.radiance->at(x, y, 0);
        green += with.radiance->at(x, y, 1);
        sum_maps += with.radiance->at(x, y, 0);
        sum_traced += traced.radiance->at(x, y, 0);
        sum_exact += exact.radiance->at(x, y, 0);
      }
    }
  ASSERT_GT(near_wall, 20u) << "the camera does not see the floor beside the wall";
  EXPECT_GT(red, 0.0);
  EXPECT_GT(red, 3.0 * green) << "the floor beside the red wall is not red: R " << red << " G " << green;
  EXPECT_NEAR(sum_maps, sum_traced, 0.25 * sum_traced) << "the distance maps' estimate strays from the traced one";
  EXPECT_NEAR(sum_exact, sum_traced, 0.25 * sum_traced) << "the exact variant strays from the traced estimate";
}

// A glossy metal floor: the gather mixes vMF samples of the BRDF's SG lobe with cosine samples
// and weights them by the mixture's pdf. Cosine sampling alone estimates the same integral (with
// more noise): the two must agree on average (every hit traced, so only the sampling differs).
TEST_F(IndirectTest, SpecularLobeSamplingIsUnbiased) {
  const Scene scene = floor_and_wall(true);
  FrameRenderer r(*context);
  prepare(r, scene, 8, 4);
  FrameSettings s;
  s.width = s.height = 32;
  s.camera = Camera{{-1.6f, 1.2f, 0.0f}, {0.3f, 0.2f, 0.0f}, {0.0f, 1.0f, 0.0f}, 50.0f};
  s.shading = Shading::Indirect;
  s.samples = 512;
  s.trace_all = true;
  s.read_aovs = true;
  const FrameResult mixture = r.render(s);
  s.specular_sampling = false;
  const FrameResult cosine = r.render(s);
  const uint32_t mat = aov_channel("material_id");
  double a = 0.0, b = 0.0;
  for (uint32_t y = 0; y < s.height; ++y)
    for (uint32_t x = 0; x < s.width; ++x)
      if (mixture.aovs->at(x, y, mat) == 0.0f) {
        a += mixture.radiance->at(x, y, 0);
        b += cosine.radiance->at(x, y, 0);
        ASSERT_TRUE(std::isfinite(mixture.radiance->at(x, y, 0)));
      }
  ASSERT_GT(b, 0.0);
  EXPECT_NEAR(a, b, 0.1 * b) << "mixture " << a << " against cosine-only " << b;
}

// A gold metal wall reflects the sun onto the floor beside it: the floor's indirect light there is
// the wall's specular light toward the floor, which the gather must re-evaluate for the direction
// x_k -> x (the wall has no diffuse light to read from the screen). Seen from a camera that shows
// the wall, the hits are shaded from the screen's stored SG parameters; from straight above, the
// wall is edge-on and the hits fall back to object space. The two must agree on the same floor
// strip. (Without the re-evaluation the first camera's strip gets 0.009 instead of 0.45; with the
// camera's direction instead of x_k -> x it fails too.)
TEST_F(IndirectTest, GlossyHitsAreReevaluatedTowardTheGatheringPoint) {
  const Scene scene = floor_and_wall(false, true);
  FrameRenderer r(*context);
  prepare(r, scene, 16, 16);
  FrameSettings s;
  s.width = s.height = 48;
  s.shading = Shading::Indirect;
  s.samples = 256;
  s.read_aovs = true;
  s.read_indirect_aovs = true;
  const auto strip_mean = [&](const FrameResult& f, double* fell_back) {
    const uint32_t mat = aov_channel("material_id"), px = aov_channel("P.X"), pz = aov_channel("P.Z");
    double sum = 0.0, fb = 0.0;
    uint32_t n = 0;
    for (uint32_t y = 0; y < s.height; ++y)
      for (uint32_t x = 0; x < s.width; ++x) {
        const float m = f.aovs->at(x, y, mat), wx = f.aovs->at(x, y, px), wz = f.aovs->at(x, y, pz);
        if (m != 0.0f || wx < 0.1f || wx > 0.5f || std::abs(wz) > 0.5f) continue;
        EXPECT_TRUE(std::isfinite(f.radiance->at(x, y, 0)));
        sum += f.radiance->at(x, y, 0);
        fb += f.indirect_aovs->at(x, y, 6);
        ++n;
      }
    EXPECT_GT(n, 30u) << "the camera does not see the floor strip";
    *fell_back = n ? fb / n : 0.0;
    return n ? sum / n : 0.0;
  };
  s.camera = Camera{{-1.6f, 1.2f, 0.0f}, {0.3f, 0.2f, 0.0f}, {0.0f, 1.0f, 0.0f}, 50.0f};
  double screen_fell_back = 0.0, above_fell_back = 0.0;
  const double screen = strip_mean(r.render(s), &screen_fell_back);
  s.camera = Camera{{0.3f, 2.5f, 0.0f}, {0.3f, 0.0f, 0.0f}, {1.0f, 0.0f, 0.0f}, 40.0f};
  const double above = strip_mean(r.render(s), &above_fell_back);
  // From above, at N_s 32, the fallback's samples are queued for the indirect-fallback pass;
  // traced in place instead they must give the same light (the queue keeps the direction in
  // 2 x 16 bits and the throughput in halves).
  s.samples = 32;
  double queued_fell_back = 0.0, in_place_fell_back = 0.0;
  const FrameResult queued_frame = r.render(s);
  EXPECT_TRUE(ran_pass(queued_frame, "indirect-fallback")) << "N_s 32 with the fallback should run the indirect-fallback pass";
  const double queued = strip_mean(queued_frame, &queued_fell_back);
  s.deferred_fallback = false;
  const FrameResult in_place_frame = r.render(s);
  EXPECT_FALSE(ran_pass(in_place_frame, "indirect-fallback"));
  const double in_place = strip_mean(in_place_frame, &in_place_fell_back);
  EXPECT_GT(queued_fell_back, 0.1);
  EXPECT_EQ(queued_fell_back, in_place_fell_back);
  EXPECT_NEAR(queued, in_place, 2e-3 * in_place) << "queued " << queued << " against traced in place " << in_place;
  EXPECT_GT(screen, 0.05) << "no light from the metal wall: its specular light was not re-evaluated";
  EXPECT_LT(screen_fell_back, 0.5 * above_fell_back) << "the first camera should find the wall on screen";
  EXPECT_NEAR(screen, above, 0.15 * above) << "screen re-evaluation " << screen << " against object space " << above
                                           << " (fell back: " << screen_fell_back << " / " << above_fell_back << ")";
}

// The combined frame with the deferred fallback (queue reset, gather, indirect-fallback,
// indirect-resolve) under synchronization validation: the graph's barriers leave nothing to report,
// also on a second frame that finds its pooled resources.
class SyncValidatedIndirectTest : public test::GpuTest {
 protected:
  bool synchronization_validation() const override { return true; }
};

TEST_F(SyncValidatedIndirectTest, DeferredFallbackFrameHasNoHazards) {
  const Scene scene = floor_and_wall();
  FrameRenderer r(*context);
  prepare(r, scene, 8, 4);
  FrameSettings s;
  s.width = s.height = 24;
  s.camera = Camera{{-1.6f, 1.2f, 0.0f}, {0.3f, 0.2f, 0.0f}, {0.0f, 1.0f, 0.0f}, 50.0f};
  s.shading = Shading::Combined;
  s.samples = 8;
  for (int i = 0; i < 2; ++i) {
    const FrameResult f = r.render(s);
    ASSERT_TRUE(f.radiance);
    EXPECT_TRUE(ran_pass(f, "indirect-resolve"));
  }
}

}  // namespace
}  // namespace sgb
