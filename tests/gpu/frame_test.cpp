// The first frame: the environment seen by a perspective camera, checked against the lookup
// convention of METHOD.md section 5 with the sun of rooitou_park_1k.hdr; culling of outputs that
// are not requested; the preview.
#include <gtest/gtest.h>

#include <cmath>

#include "frame/frame.h"
#include "gpu_test_support.h"
#include "image/environment_map.h"

namespace sgb {
namespace {

using test::GpuTest;

struct Peak {
  uint32_t x = 0, y = 0;
  float value = -1.0f;
};

// Brightest texel by luminance (first three channels).
Peak brightest(const ImageF& img) {
  Peak p;
  for (uint32_t y = 0; y < img.height; ++y)
    for (uint32_t x = 0; x < img.width; ++x) {
      float l = 0.2126f * img.at(x, y, 0) + 0.7152f * img.at(x, y, 1) + 0.0722f * img.at(x, y, 2);
      if (l > p.value) p = {x, y, l};
    }
  return p;
}

class FrameTest : public GpuTest {
 protected:
  void SetUp() override {
    GpuTest::SetUp();
    map = load_environment_map(test::scene_file("rooitou_park_1k.hdr"));
    renderer = std::make_unique<FrameRenderer>(*context);
    renderer->set_environment(map);
  }
  void TearDown() override {
    renderer.reset();
    GpuTest::TearDown();
  }
  glm::vec3 sun_direction() const {
    Peak sun = brightest(map.radiance);
    double u = (sun.x + 0.5) / map.radiance.width, v = (sun.y + 0.5) / map.radiance.height;
    double dx, dy, dz;
    equirect_to_direction(u, v, dx, dy, dz);
    return glm::vec3(float(dx), float(dy), float(dz));
  }
  EnvironmentMap map;
  std::unique_ptr<FrameRenderer> renderer;
};

TEST_F(FrameTest, SunTexelIsWhereTheIssueSaysItIs) {
  Peak sun = brightest(map.radiance);
  EXPECT_NEAR((sun.x + 0.5) / map.radiance.width, 0.600, 0.005);
  EXPECT_NEAR((sun.y + 0.5) / map.radiance.height, 0.442, 0.005);
}

TEST_F(FrameTest, SunLandsWhereTheLookupConventionProjectsIt) {
  const glm::vec3 sun = sun_direction();
  // Aim the camera away from the sun by a few degrees so that the sun lands off-centre: a sign
  // error in u (mirror) or a quarter-turn offset would move it elsewhere.
  const glm::vec3 side = glm::normalize(glm::cross(sun, glm::vec3(0, 1, 0)));
  FrameSettings s;
  s.width = 128;
  s.height = 96;
  s.camera.eye = glm::vec3(0.0f);
  s.camera.target = glm::normalize(sun + 0.15f * side + glm::vec3(0, 0.08f, 0));
  s.camera.yfov_deg = 40.0f;
  FrameResult r = renderer->render(s);
  ASSERT_TRUE(r.radiance);
  glm::vec2 expected;
  ASSERT_TRUE(project_direction(s.camera, s.width, s.height, sun, expected));
  ASSERT_GT(expected.x, 10.0f);
  ASSERT_LT(expected.x, s.width - 10.0f);
  Peak peak = brightest(*r.radiance);
  EXPECT_NEAR(peak.x + 0.5f, expected.x, 1.5f);
  EXPECT_NEAR(peak.y + 0.5f, expected.y, 1.5f);
  // The sun is the brightest thing in the map by orders of magnitude: the render must show it.
  EXPECT_GT(peak.value, 1000.0f);
}

TEST_F(FrameTest, RotatingTheEnvironmentMovesTheSunAboutY) {
  const glm::vec3 sun = sun_direction();
  const float angle_deg = 30.0f;
  const float a = glm::radians(angle_deg);
  // Rotating the environment by +a about +Y moves a feature at d to R_y(a) d.
  const glm::vec3 moved(std::cos(a) * sun.x + std::sin(a) * sun.z, sun.y, -std::sin(a) * sun.x + std::cos(a) * sun.z);
  FrameSettings s;
  s.width = 128;
  s.height = 96;
  s.camera.eye = glm::vec3(0.0f);
  s.camera.target = moved;
  s.env_rotation_deg = angle_deg;
  FrameResult r = renderer->render(s);
  Peak peak = brightest(*r.radiance);
  EXPECT_NEAR(peak.x + 0.5f, 64.0f, 1.5f);
  EXPECT_NEAR(peak.y + 0.5f, 48.0f, 1.5f);
}

TEST_F(FrameTest, IntensityScalesRadianceLinearly) {
  FrameSettings s;
  s.width = 32;
  s.height = 24;
  FrameResult one = renderer->render(s);
  s.env_intensity = 2.5f;
  FrameResult scaled = renderer->render(s);
  for (size_t i = 0; i < one.radiance->texels.size(); i += 4)
    ASSERT_FLOAT_EQ(scaled.radiance->texels[i], 2.5f * one.radiance->texels[i]);
}

TEST_F(FrameTest, PreviewPassIsCulledWhenNotRequested) {
  FrameSettings s;
  s.width = 64;
  s.height = 48;
  s.dump_graph = true;
  FrameResult r = renderer->render(s);
  ASSERT_EQ(r.report.culled.size(), 1u);
  EXPECT_EQ(r.report.culled[0], "tonemap-preview");
  EXPECT_FALSE(r.preview_rgba8);
  EXPECT_NE(r.graph_dump.find("culled"), std::string::npos) << r.graph_dump;
  EXPECT_NE(r.graph_dump.find("tonemap-preview"), std::string::npos) << r.graph_dump;
  for (const graph::PassTiming& t : r.report.passes) EXPECT_NE(t.name, "tonemap-preview");
}

TEST_F(FrameTest, PreviewPassRunsWhenRequestedAndEncodesSrgb) {
  FrameSettings s;
  s.width = 64;
  s.height = 48;
  s.read_preview = true;
  FrameResult r = renderer->render(s);
  EXPECT_TRUE(r.report.culled.empty());
  ASSERT_TRUE(r.preview_rgba8);
  ASSERT_TRUE(r.radiance);
  // Check a few pixels against the sRGB curve applied on the host.
  for (uint32_t i : {0u, 1000u, 3071u}) {
    for (int c = 0; c < 3; ++c) {
      float lin = std::clamp(r.radiance->texels[i * 4 + c], 0.0f, 1.0f);
      float enc = lin <= 0.0031308f ? lin * 12.92f : 1.055f * std::pow(lin, 1.0f / 2.4f) - 0.055f;
      EXPECT_NEAR((*r.preview_rgba8)[i * 4 + c], enc * 255.0f, 1.01f) << "pixel " << i << " channel " << c;
    }
  }
}

TEST_F(FrameTest, EveryPassIsTimed) {
  FrameSettings s;
  s.width = 64;
  s.height = 48;
  FrameResult r = renderer->render(s);
  ASSERT_EQ(r.report.passes.size(), 2u);
  EXPECT_EQ(r.report.passes[0].name, "env-background");
  EXPECT_EQ(r.report.passes[1].name, "readback-radiance");
  EXPECT_GT(r.report.passes[0].gpu_ms, 0.0);
  EXPECT_GE(r.report.gpu_total_ms, r.report.passes[0].gpu_ms);
}

// The whole frame (upload, compute, layout transitions, copies, readback) under
// synchronization validation, on a small image: the graph's barriers leave nothing to report.
class SyncValidatedFrameTest : public GpuTest {
 protected:
  bool synchronization_validation() const override { return true; }
};

TEST_F(SyncValidatedFrameTest, FrameWithPreviewHasNoHazards) {
  FrameRenderer renderer(*context);
  renderer.set_environment(load_environment_map(test::scene_file("kloofendal_overcast_1k.hdr")));
  FrameSettings s;
  s.width = 32;
  s.height = 24;
  s.read_preview = true;
  for (int i = 0; i < 2; ++i) {  // the second frame finds pooled images in their old layouts
    FrameResult r = renderer.render(s);
    ASSERT_TRUE(r.radiance && r.preview_rgba8);
  }
}

}  // namespace
}  // namespace sgb
