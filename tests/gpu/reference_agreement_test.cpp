// The reference tracer and the renderer see the same thing: the same camera rays (coverage equals
// the G-buffer's hit mask), the same environment (background pixels equal to float rounding)
// with rotation and intensity applied the same way. Without this, every later comparison against
// the reference would measure a camera or lookup mismatch instead of the method's error.
#include <gtest/gtest.h>

#include <cmath>

#include "frame/frame.h"
#include "gpu_test_support.h"
#include "image/environment_map.h"
#include "reference/environment_light.h"
#include "reference/path_tracer.h"
#include "scene/manifest.h"
#include "scene/scene.h"

namespace sgb {
namespace {

using test::GpuTest;

// The largest change of channel c of the lookup when d moves by 2e-6 rad in any of 4 directions.
double sensitivity(const reference::EnvironmentLight& env, const glm::dvec3& d, int c) {
  glm::dvec3 t = glm::normalize(glm::cross(d, std::abs(d.y) < 0.9 ? glm::dvec3(0, 1, 0) : glm::dvec3(1, 0, 0)));
  glm::dvec3 b = glm::cross(d, t);
  const double l = env.eval(d)[c];
  double most = 0.0;
  for (const glm::dvec3& e : {t, -t, b, -b}) most = std::max(most, std::abs(env.eval(glm::normalize(d + 2e-6 * e))[c] - l));
  return most;
}

class ReferenceAgreementTest : public GpuTest {};

TEST_F(ReferenceAgreementTest, CoverageAndBackgroundMatchTheRenderer) {
  const Scene scene = load_gltf(test::scene_file("paper_scene.glb"));
  const EnvironmentMap map = load_environment_map(test::scene_file("rooitou_park_1k.hdr"));
  const uint32_t w = 96, h = 72;
  for (float rotation : {0.0f, 137.0f}) {
    FrameSettings fs;
    fs.width = w;
    fs.height = h;
    fs.camera = resolve_camera(load_scene(test::scene_file("paper.json")), &scene);
    fs.env_rotation_deg = rotation;
    fs.env_intensity = 0.7f;
    fs.read_aovs = true;
    FrameRenderer renderer(*context);
    renderer.set_environment(map);
    renderer.set_scene(scene);
    const FrameResult frame = renderer.render(fs);

    const reference::ReferenceTracer tracer(&scene, map.radiance, rotation, 0.7, fs.camera);
    reference::ReferenceSettings st;
    st.width = w;
    st.height = h;
    st.spp = 1;
    st.mode = reference::Mode::Direct;
    st.filter = reference::PixelFilter::PixelCentre;  // the renderer's --aa off rays
    const reference::ReferenceImage ref = tracer.render(st);

    const reference::EnvironmentLight env(map.radiance, rotation, 0.7);
    std::vector<glm::dvec3> dirs;
    const gpu::CameraRays basis = camera_ray_basis(fs.camera, w, h);
    for (uint32_t y = 0; y < h; ++y)
      for (uint32_t x = 0; x < w; ++x) dirs.push_back(glm::dvec3(camera_direction(basis, x, y, w, h)));
    uint32_t misses = 0, coverage_differs = 0, beyond = 0;
    double max_rel = 0.0;
    for (uint32_t y = 0; y < h; ++y)
      for (uint32_t x = 0; x < w; ++x) {
        const bool gpu_hit = frame.aovs->at(x, y, aov_channel("triangle_id")) >= 0.0f;
        const bool ref_hit = ref.coverage.at(x, y, 0) > 0.5f;
        if (gpu_hit != ref_hit) {
          ++coverage_differs;
          continue;
        }
        if (gpu_hit) continue;
        ++misses;
        for (uint32_t c = 0; c < 3; ++c) {
          const double a = frame.radiance->at(x, y, c), b = ref.radiance.at(x, y, c);
          // Float on the device: the direction is good to a few 1e-7 rad, which near the sun's
          // edge (64,890 next to 1) moves the filtered value a lot. The tolerance is what moving
          // the direction by 2e-6 rad changes in the exact (double) lookup, plus 1e-5 relative.
          const double tolerance = 1e-5 * std::abs(b) + sensitivity(env, dirs[size_t(y) * w + x], c);
          if (std::abs(a - b) > tolerance) ++beyond;
          max_rel = std::max(max_rel, std::abs(a - b) / std::max(1e-3, std::abs(b)));
        }
      }
    std::printf("rotation %g: %u background pixels, largest relative difference %.3g, %u coverage differences\n",
                rotation, misses, max_rel, coverage_differs);
    SCOPED_TRACE(testing::Message() << "rotation " << rotation);
    // A pixel whose centre ray passes exactly through a silhouette edge may go either way.
    EXPECT_LE(coverage_differs, 2u);
    EXPECT_GT(misses, w * h / 10);
    EXPECT_EQ(beyond, 0u) << "largest relative difference " << max_rel;
  }
}

}  // namespace
}  // namespace sgb
