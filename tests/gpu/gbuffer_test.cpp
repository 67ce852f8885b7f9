// The G-buffer pass against an independent ray tracer: on the paper scene every pixel's triangle,
// position and depth must be what Embree finds for the same camera ray. Misses must show exactly
// the environment background that the env-background pass renders.
#include <gtest/gtest.h>

#include <bit>
#include <cmath>

#include "frame/frame.h"
#include "gpu_test_support.h"
#include "image/environment_map.h"
#include "scene/embree_scene.h"
#include "scene/manifest.h"
#include "scene/scene.h"
#include "passes/gbuffer_pass.h"

namespace sgb {
namespace {

using test::GpuTest;

constexpr uint32_t kWidth = 160, kHeight = 120;

class GBufferTest : public GpuTest {
 protected:
  static void SetUpTestSuite() {
    scene_ = new Scene(load_gltf(test::scene_file("paper_scene.glb")));
    map_ = new EnvironmentMap(load_environment_map(test::scene_file("rooitou_park_1k.hdr")));
  }
  static void TearDownTestSuite() {
    delete scene_;
    delete map_;
  }
  FrameSettings settings() const {
    FrameSettings s;
    s.width = kWidth;
    s.height = kHeight;
    s.camera = resolve_camera(load_scene(test::scene_file("paper.json")), scene_);
    s.read_aovs = true;
    return s;
  }
  static Scene* scene_;
  static EnvironmentMap* map_;
};
Scene* GBufferTest::scene_ = nullptr;
EnvironmentMap* GBufferTest::map_ = nullptr;

// The shader's ray for pixel (x, y).
gpu::Ray camera_ray(const Camera& camera, uint32_t x, uint32_t y) {
  const glm::vec3 d = camera_direction(camera_ray_basis(camera, kWidth, kHeight), x, y, kWidth, kHeight);
  return gpu::Ray{glm::vec4(camera.eye, 0.0f), glm::vec4(d, std::numeric_limits<float>::infinity())};
}

TEST_F(GBufferTest, PaperSceneMatchesEmbreePixelByPixel) {
  FrameRenderer renderer(*context);
  renderer.set_environment(*map_);
  renderer.set_scene(*scene_);
  const FrameSettings s = settings();
  const FrameResult frame = renderer.render(s);
  ASSERT_TRUE(frame.aovs.has_value());
  const ImageF& aov = *frame.aovs;
  const EmbreeScene embree(scene_->positions, scene_->triangles);
  const CameraFrame cf = camera_frame(s.camera);

  uint32_t hits = 0, same = 0, differ_at_edge = 0, differ_inside = 0;
  double max_position_error = 0.0, max_depth_error = 0.0, max_normal_error = 0.0;
  for (uint32_t y = 0; y < kHeight; ++y)
    for (uint32_t x = 0; x < kWidth; ++x) {
      const gpu::Ray ray = camera_ray(s.camera, x, y);
      const gpu::RayHit e = embree.intersect(ray);
      const float id = aov.at(x, y, aov_channel("triangle_id"));
      const uint32_t gpu_triangle = id < 0.0f ? SGB_BVH_INVALID : uint32_t(id);
      if (e.triangle != SGB_BVH_INVALID) ++hits;
      if (gpu_triangle == e.triangle) {
        ++same;
        if (e.triangle == SGB_BVH_INVALID) continue;
        const glm::vec3 p_embree = glm::vec3(ray.origin_tmin) + e.t * glm::vec3(ray.direction_tmax);
        const glm::vec3 p(aov.at(x, y, aov_channel("P.X")), aov.at(x, y, aov_channel("P.Y")), aov.at(x, y, aov_channel("P.Z")));
        max_position_error = std::max(max_position_error, double(glm::length(p - p_embree)));
        max_depth_error = std::max(max_depth_error, double(std::fabs(aov.at(x, y, aov_channel("Z")) -
                                                                     glm::dot(p_embree - s.camera.eye, cf.forward))));
        // The geometric normal is the triangle's, facing the camera.
        const glm::uvec3 t = scene_->triangles[e.triangle];
        glm::vec3 ng = glm::normalize(glm::cross(scene_->positions[t.y] - scene_->positions[t.x],
                                                 scene_->positions[t.z] - scene_->positions[t.x]));
        if (glm::dot(ng, glm::vec3(ray.direction_tmax)) > 0.0f) ng = -ng;
        const glm::vec3 g(aov.at(x, y, aov_channel("Ng.X")), aov.at(x, y, aov_channel("Ng.Y")), aov.at(x, y, aov_channel("Ng.Z")));
        max_normal_error = std::max(max_normal_error, double(glm::length(g - ng)));
        EXPECT_EQ(uint32_t(aov.at(x, y, aov_channel("material_id"))), scene_->triangle_materials[e.triangle]);
      } else {
        // Rays through a shared edge may pick either triangle (or, through a silhouette edge, miss).
        const float edge = std::min({e.u, e.v, 1.0f - e.u - e.v});
        const float gpu_edge = std::min({aov.at(x, y, aov_channel("bary.U")), aov.at(x, y, aov_channel("bary.V")),
                                         1.0f - aov.at(x, y, aov_channel("bary.U")) - aov.at(x, y, aov_channel("bary.V"))});
        const bool at_edge = (e.triangle == SGB_BVH_INVALID || edge < 1e-3f) && (gpu_triangle == SGB_BVH_INVALID || gpu_edge < 1e-3f);
        (at_edge ? differ_at_edge : differ_inside)++;
      }
    }
  const uint32_t pixels = kWidth * kHeight;
  std::printf("G-buffer vs Embree: %u pixels, %u hit, %u same triangle, %u differ at an edge, %u differ inside; "
              "max position error %.3g, depth %.3g, normal %.3g\n",
              pixels, hits, same, differ_at_edge, differ_inside, max_position_error, max_depth_error, max_normal_error);
  EXPECT_GT(hits, pixels / 3) << "the paper camera sees the dragon, floor and box";
  EXPECT_EQ(differ_inside, 0u);
  EXPECT_GE(double(same) / pixels, 0.999);
  // Positions: barycentric interpolation against origin + t d, at distance ~3: float rounding.
  EXPECT_LT(max_position_error, 1e-5 * 4.0);
  EXPECT_LT(max_depth_error, 1e-5 * 4.0);
  EXPECT_LT(max_normal_error, 1e-4);
}

TEST_F(GBufferTest, MissesShowExactlyTheEnvironmentBackground) {
  FrameRenderer with_scene(*context), without(*context);
  with_scene.set_environment(*map_);
  with_scene.set_scene(*scene_);
  without.set_environment(*map_);
  FrameSettings s = settings();
  const FrameResult a = with_scene.render(s);
  s.read_aovs = false;
  const FrameResult b = without.render(s);
  uint32_t misses = 0;
  for (uint32_t y = 0; y < kHeight; ++y)
    for (uint32_t x = 0; x < kWidth; ++x) {
      const bool hit = a.aovs->at(x, y, aov_channel("triangle_id")) >= 0.0f;
      for (uint32_t c = 0; c < 4; ++c) {
        if (hit) {
          EXPECT_EQ(a.radiance->at(x, y, c), c == 3 ? 1.0f : 0.0f) << x << "," << y;
        } else {
          EXPECT_EQ(std::bit_cast<uint32_t>(a.radiance->at(x, y, c)), std::bit_cast<uint32_t>(b.radiance->at(x, y, c)))
              << "pixel " << x << "," << y << " channel " << c;
        }
      }
      misses += hit ? 0 : 1;
    }
  EXPECT_GT(misses, kWidth * kHeight / 10) << "the sky must be visible above the floor";
  // Without a scene nothing is traced: env-background runs instead of gbuffer.
  auto names = [](const FrameResult& r) {
    std::vector<std::string> n;
    for (const auto& p : r.report.passes) n.push_back(p.name);
    return n;
  };
  EXPECT_NE(std::find(names(a).begin(), names(a).end(), "gbuffer"), names(a).end());
  const auto nb = names(b);
  EXPECT_EQ(std::find(nb.begin(), nb.end(), "gbuffer"), nb.end());
  EXPECT_NE(std::find(nb.begin(), nb.end(), "env-background"), nb.end());
}

TEST_F(GBufferTest, AovsWithoutASceneAreAnError) {
  FrameRenderer renderer(*context);
  renderer.set_environment(*map_);
  FrameSettings s = settings();
  try {
    renderer.render(s);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("set_scene"), std::string::npos) << e.what();
  }
}

TEST_F(GBufferTest, ImageTooLargeForTheDeviceMemoryIsAClearError) {
  FrameRenderer renderer(*context);
  renderer.set_environment(*map_);
  renderer.set_scene(*scene_);
  FrameSettings s = settings();
  const uint64_t max_pixels = passes::gbuffer_max_pixels(context->largest_device_local_heap_bytes());
  s.width = 16384;
  s.height = uint32_t(std::min<uint64_t>(16384, max_pixels / s.width + 1));
  if (uint64_t(s.width) * s.height <= max_pixels) GTEST_SKIP() << "this device's heap holds a 16384x16384 G-buffer";
  try {
    renderer.render(s);
    FAIL() << "expected an error for " << s.width << "x" << s.height;
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(std::to_string(s.width) + "x" + std::to_string(s.height)), std::string::npos) << msg;
    EXPECT_NE(msg.find("smaller image"), std::string::npos) << msg;
  }
}

}  // namespace
}  // namespace sgb
