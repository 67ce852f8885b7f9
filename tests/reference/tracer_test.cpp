// The reference path tracer against closed forms (issue 4, item 4): white furnaces, an area light
// over a Lambert plane, the three sampling techniques against each other, direct + indirect
// against the depth-2 full render, error against 1/sqrt(spp), determinism and the cache.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>

#include "image/environment_map.h"
#include "core/error.h"
#include "image/metrics.h"
#include "reference/brdf.h"
#include "reference/path_tracer.h"
#include "reference/reference_io.h"
#include "reference_scenes.h"
#include "scene/scene.h"
#include "support/test_helpers.h"

using namespace sgb;
using namespace sgb::reference;
namespace fs = std::filesystem;

namespace {

constexpr double kPi = std::numbers::pi;

std::string cache_dir() { return (fs::path(SGB_TEST_OUTPUT_DIR) / "reference-cache").string(); }

// Per-pixel agreement of two independent estimates of the same image: z = (a - b) / sqrt(va + vb).
struct Agreement {
  double mean_z = 0.0;        // should be ~0
  double rms_z = 0.0;         // ~1 when the variances are right
  double outliers = 0.0;      // share of |z| > 5
  double mean_a = 0.0, mean_b = 0.0, mean_sigma = 0.0;  // image means and their standard error
  size_t pixels = 0;
  size_t noisy = 0;
};

Agreement agreement(const ReferenceImage& a, const ReferenceImage& b, const ImageF* mask = nullptr) {
  Agreement r;
  double var_sum = 0.0;
  for (size_t p = 0; p < size_t(a.radiance.width) * a.radiance.height; ++p) {
    if (mask && !(mask->texels[p] > 0.5f)) continue;
    for (int c = 0; c < 3; ++c) {
      const double x = a.radiance.texels[3 * p + c], y = b.radiance.texels[3 * p + c];
      const double v = double(a.variance.texels[3 * p + c]) + b.variance.texels[3 * p + c];
      r.mean_a += x;
      r.mean_b += y;
      var_sum += v;
      ++r.pixels;
      if (v > 0.0) {  // pixels without noise (background) carry no z
        const double z = (x - y) / std::sqrt(v);
        r.mean_z += z;
        r.rms_z += z * z;
        if (std::abs(z) > 5.0) r.outliers += 1.0;
        ++r.noisy;
      }
    }
  }
  const double n = double(r.pixels);
  r.mean_a /= n;
  r.mean_b /= n;
  r.mean_sigma = std::sqrt(var_sum) / n;
  const double nz = double(std::max<size_t>(r.noisy, 1));
  r.mean_z /= nz;
  r.rms_z = std::sqrt(r.rms_z / nz);
  r.outliers /= nz;
  return r;
}

void expect_agree(const ReferenceImage& a, const ReferenceImage& b, const std::string& what, const ImageF* mask = nullptr) {
  const Agreement g = agreement(a, b, mask);
  SCOPED_TRACE(what);
  // Image means within 4 standard errors, and per pixel no structure: mean z near 0, z spread
  // near 1 (the variance estimates of heavy-tailed pixels are themselves noisy: loose bounds).
  EXPECT_NEAR(g.mean_a, g.mean_b, 4.0 * g.mean_sigma + 1e-9) << "means " << g.mean_a << " vs " << g.mean_b;
  EXPECT_LT(std::abs(g.mean_z), 0.1) << "mean z " << g.mean_z;
  EXPECT_GT(g.rms_z, 0.6) << "rms z " << g.rms_z;
  EXPECT_LT(g.rms_z, 1.5) << "rms z " << g.rms_z;
  EXPECT_LT(g.outliers, 0.005) << "share |z| > 5: " << g.outliers;
}

Camera camera(glm::vec3 eye, glm::vec3 target, glm::vec3 up, float fov) {
  Camera c;
  c.eye = eye;
  c.target = target;
  c.up = up;
  c.yfov_deg = fov;
  return c;
}

ReferenceSettings settings(uint32_t w, uint32_t h, uint32_t spp, Mode mode, uint64_t seed = 1) {
  ReferenceSettings s;
  s.width = w;
  s.height = h;
  s.spp = spp;
  s.mode = mode;
  s.seed = seed;
  return s;
}

// Where pixel (x, y)'s centre ray meets the plane y = 0.
glm::dvec3 floor_hit(const Camera& cam, uint32_t x, uint32_t y, uint32_t w, uint32_t h) {
  const gpu::CameraRays basis = camera_ray_basis(cam, w, h);
  const glm::dvec3 d = camera_direction(basis, x, y, w, h);
  const glm::dvec3 o(cam.eye);
  return o + d * (-o.y / d.y);
}

struct PaperScene {
  Scene scene = load_gltf(SGB_SCENES_DIR "/paper_scene.glb");
  Camera cam = *scene.camera;
};
const PaperScene& paper() {
  static const PaperScene p;
  return p;
}

}  // namespace

TEST(Furnace, WhiteLambertPlaneUnderUniformSkyReflectsIt) {
  Scene s;
  s.materials = {test::lambert(1.0f), test::lambert(0.5f)};
  test::add_square(s, 50.0f, 0.0f, true, 0);
  test::finish(s);
  const Camera cam = camera({0, 2, 3}, {0, 0, 0}, {0, 1, 0}, 40);
  const ReferenceTracer tracer(&s, test::constant_environment(1.0f), 0.0, 1.0, cam);
  for (LightSampling sampling : {LightSampling::Mis, LightSampling::LightOnly, LightSampling::BrdfOnly}) {
    ReferenceSettings st = settings(24, 16, 64, Mode::Direct);
    st.sampling = sampling;
    const ReferenceImage img = tracer.render(st);
    double mean = 0.0;
    for (size_t p = 0; p < 24 * 16; ++p) {
      ASSERT_EQ(img.coverage.texels[p], 1.0f);
      mean += img.radiance.texels[3 * p];
      // Per pixel within 5 sigma (cosine sampling of a uniform sky has no variance: exactly 1).
      ASSERT_NEAR(img.radiance.texels[3 * p], 1.0, 5.0 * std::sqrt(img.variance.texels[3 * p]) + 1e-6)
          << to_string(sampling) << " pixel " << p;
    }
    EXPECT_NEAR(mean / (24 * 16), 1.0, 0.01) << to_string(sampling);
  }
}

TEST(Furnace, ConvexSphereReflectsTheSkyTimesItsAlbedo) {
  Scene s;
  s.materials = {test::lambert(0.5f)};
  test::add_sphere(s, {0, 0, 0}, 1.0f, 64, 0);
  test::finish(s);
  const Camera cam = camera({0, 0, 4}, {0, 0, 0}, {0, 1, 0}, 35);
  const ReferenceTracer tracer(&s, test::constant_environment(2.0f), 0.0, 1.0, cam);
  ReferenceSettings st = settings(32, 32, 32, Mode::Full);
  st.max_depth = 16;
  const ReferenceImage img = tracer.render(st);
  size_t hits = 0;
  for (size_t p = 0; p < 32 * 32; ++p) {
    const double expect = img.coverage.texels[p] > 0.5f ? 1.0 : 2.0;  // albedo 0.5 x sky 2, or the sky itself
    hits += img.coverage.texels[p] > 0.5f;
    for (int c = 0; c < 3; ++c)
      ASSERT_NEAR(img.radiance.texels[3 * p + c], expect, 5.0 * std::sqrt(img.variance.texels[3 * p + c]) + 1e-5) << p;
  }
  EXPECT_GT(hits, 400u);
}

TEST(Furnace, ConcaveWhiteSceneWithAllBouncesEqualsTheSky) {
  // Albedo 1 everywhere and a uniform sky: L = 1 is the solution of the rendering equation for
  // any geometry, however concave, once every bounce is counted.
  Scene s;
  s.materials = {test::lambert(1.0f)};
  test::add_square(s, 2.0f, 0.0f, true, 0);
  test::add_sphere(s, {0, 0.5f, 0}, 0.5f, 48, 0);
  test::add_sphere(s, {0.9f, 0.35f, -0.3f}, 0.35f, 32, 0);
  test::finish(s);
  const Camera cam = camera({0.5f, 1.2f, 2.5f}, {0.3f, 0.3f, 0}, {0, 1, 0}, 45);
  const ReferenceTracer tracer(&s, test::constant_environment(1.0f), 0.0, 1.0, cam);
  ReferenceSettings st = settings(32, 24, 64, Mode::Full);
  st.max_depth = 256;
  const ReferenceImage img = tracer.render(st);
  double mean = 0.0, var = 0.0;
  for (size_t p = 0; p < 32 * 24; ++p) {
    mean += img.radiance.texels[3 * p];
    var += img.variance.texels[3 * p];
    ASSERT_NEAR(img.radiance.texels[3 * p], 1.0, 5.0 * std::sqrt(img.variance.texels[3 * p]) + 1e-5) << p;
  }
  mean /= 32 * 24;
  EXPECT_NEAR(mean, 1.0, 4.0 * std::sqrt(var) / (32 * 24));
  // With only two bounces the same scene is darker where it is concave: the furnace is not
  // passed trivially.
  st.max_depth = 2;
  const ReferenceImage two = tracer.render(st);
  double mean_two = 0.0;
  for (size_t p = 0; p < 32 * 24; ++p) mean_two += two.radiance.texels[3 * p];
  EXPECT_LT(mean_two / (32 * 24), mean - 0.005);
}

TEST(Furnace, GltfDielectricPlaneReflectsItsDirectionalAlbedo) {
  // The full glTF BRDF (Fresnel-weighted diffuse + GGX) under a uniform sky: each pixel shows the
  // directional albedo of its view direction, computed here by quadrature of the BRDF.
  Scene s;
  Material m;
  m.base_color = glm::vec3(0.9f, 0.5f, 0.2f);
  m.metallic = 0.0f;
  m.roughness = 0.5f;
  s.materials = {m};
  test::add_square(s, 50.0f, 0.0f, true, 0);
  test::finish(s);
  const Camera cam = camera({0, 1.5f, 2.5f}, {0, 0, 0}, {0, 1, 0}, 50);
  const ReferenceTracer tracer(&s, test::constant_environment(1.0f), 0.0, 1.0, cam);
  const uint32_t w = 8, h = 8;
  const ReferenceImage img = tracer.render(settings(w, h, 512, Mode::Direct));
  const BrdfParams params{glm::dvec3(m.base_color), 0.0, 0.5, 1.0};
  for (uint32_t y = 0; y < h; ++y)
    for (uint32_t x = 0; x < w; ++x) {
      const glm::dvec3 p = floor_hit(cam, x, y, w, h);
      const glm::dvec3 wo = glm::normalize(glm::dvec3(cam.eye) - p);
      // In the quadrature's frame (n = +Z): rotate so the plane normal +Y becomes +Z.
      const glm::dvec3 wo_local(wo.x, -wo.z, wo.y);
      glm::dvec3 expect(0.0);
      {
        const int nmu = 256, nphi = 512;
        const glm::dvec3 n(0, 0, 1);
        for (int i = 0; i < nmu; ++i) {
          const double mu = (i + 0.5) / nmu, sn = std::sqrt(1 - mu * mu);
          for (int j = 0; j < nphi; ++j) {
            const double phi = 2 * kPi * (j + 0.5) / nphi;
            expect += brdf_eval(params, n, wo_local, {sn * std::cos(phi), sn * std::sin(phi), mu}) * mu;
          }
        }
        expect *= 2 * kPi / (double(nmu) * nphi);
      }
      const size_t q = size_t(y) * w + x;
      for (int c = 0; c < 3; ++c)
        EXPECT_NEAR(img.radiance.texels[3 * q + c], expect[c], 5.0 * std::sqrt(img.variance.texels[3 * q + c]) + 1e-3)
            << "pixel " << x << "," << y << " channel " << c;
    }
}

TEST(AreaLight, SquareLightOverLambertPlaneMatchesTheFormFactor) {
  // A one-sided emissive square (radiance Le, facing down) at height h over a white Lambert
  // plane, black sky. The radiance reflected at a point under the light is albedo * Le * F, F the
  // form factor from a differential area to the parallel rectangle, summed over the four
  // rectangles that have the point under a corner (the classic closed form).
  const float half = 0.5f, height = 1.0f, le = 3.0f;
  Scene s;
  Material light = test::lambert(0.0f);
  light.emission = glm::vec3(le);
  s.materials = {test::lambert(1.0f), light};
  test::add_square(s, 20.0f, 0.0f, true, 0);
  test::add_square(s, half, height, false, 1);
  test::finish(s);
  const Camera cam = camera({0, 0.5f, 0}, {0, 0, 0}, {0, 0, -1}, 60);
  const ReferenceTracer tracer(&s, test::constant_environment(0.0f), 0.0, 1.0, cam);
  EXPECT_EQ(tracer.emissive_triangles(), 2u);
  const auto corner = [](double a, double b) {
    const double x = a, y = b;
    return (x / std::sqrt(1 + x * x) * std::atan(y / std::sqrt(1 + x * x)) +
            y / std::sqrt(1 + y * y) * std::atan(x / std::sqrt(1 + y * y))) / (2 * kPi);
  };
  const uint32_t w = 12, h = 12;
  for (LightSampling sampling : {LightSampling::Mis, LightSampling::LightOnly, LightSampling::BrdfOnly}) {
    ReferenceSettings st = settings(w, h, sampling == LightSampling::BrdfOnly ? 1024 : 256, Mode::Direct);
    st.sampling = sampling;
    const ReferenceImage img = tracer.render(st);
    for (uint32_t y = 0; y < h; ++y)
      for (uint32_t x = 0; x < w; ++x) {
        const glm::dvec3 p = floor_hit(cam, x, y, w, h);
        ASSERT_LT(std::max(std::abs(p.x), std::abs(p.z)), half);  // every pixel under the light
        double f = 0.0;
        for (double sx : {-1.0, 1.0})
          for (double sz : {-1.0, 1.0}) f += corner((half + sx * p.x) / height, (half + sz * p.z) / height);
        const size_t q = size_t(y) * w + x;
        EXPECT_NEAR(img.radiance.texels[3 * q], le * f, 5.0 * std::sqrt(img.variance.texels[3 * q]) + 1e-4)
            << to_string(sampling) << " pixel " << x << "," << y;
      }
  }
}

TEST(Mis, LightBrdfAndMisSamplingAgreeOnThePaperScene) {
  const PaperScene& ps = paper();
  const EnvironmentMap env = load_environment_map(SGB_SCENES_DIR "/kloofendal_overcast_1k.hdr");
  const ReferenceTracer tracer(&ps.scene, env.radiance, 0.0, 1.0, ps.cam);
  ReferenceSettings st = settings(32, 24, 256, Mode::Direct, 5);
  st.background = false;
  const ReferenceImage mis = tracer.render(st);
  st.sampling = LightSampling::LightOnly;
  st.seed = 6;
  const ReferenceImage light = tracer.render(st);
  st.sampling = LightSampling::BrdfOnly;
  st.seed = 7;
  const ReferenceImage brdf = tracer.render(st);
  expect_agree(mis, light, "mis vs light");
  expect_agree(mis, brdf, "mis vs brdf");
}

TEST(Mis, CornellBoxEmitterAndEnvironmentSamplingAgree) {
  const Scene scene = load_gltf(SGB_SCENES_DIR "/cornell.glb");
  const EnvironmentMap env = load_environment_map(SGB_SCENES_DIR "/st_fagans_interior_1k.hdr");
  const ReferenceTracer tracer(&scene, env.radiance, 0.0, 1.0, *scene.camera);
  EXPECT_GT(tracer.emissive_triangles(), 0u);
  ReferenceSettings st = settings(24, 24, 256, Mode::Combined, 11);
  const ReferenceImage mis = tracer.render(st);
  st.sampling = LightSampling::LightOnly;
  st.seed = 12;
  const ReferenceImage light = tracer.render(st);
  expect_agree(mis, light, "cornell mis vs light");
}

TEST(Modes, DirectPlusIndirectEqualsTheDepthTwoFullRender) {
  const PaperScene& ps = paper();
  const EnvironmentMap env = load_environment_map(SGB_SCENES_DIR "/rooitou_park_1k.hdr");
  const ReferenceTracer tracer(&ps.scene, env.radiance, 0.0, 1.0, ps.cam);
  const ReferenceImage direct = tracer.render(settings(32, 24, 256, Mode::Direct, 21));
  const ReferenceImage indirect = tracer.render(settings(32, 24, 256, Mode::Indirect, 22));
  ReferenceSettings st = settings(32, 24, 256, Mode::Full, 23);
  st.max_depth = 2;
  const ReferenceImage full = tracer.render(st);
  ReferenceImage sum = direct;
  for (size_t i = 0; i < sum.radiance.texels.size(); ++i) {
    sum.radiance.texels[i] += indirect.radiance.texels[i];
    sum.variance.texels[i] += indirect.variance.texels[i];
  }
  expect_agree(sum, full, "direct + indirect vs full depth 2");
  // And the indirect part is really there (the paper scene's colour bleeding): it is not a
  // comparison of two direct renders.
  const Agreement without = agreement(direct, full, &direct.coverage);
  EXPECT_GT(without.mean_b - without.mean_a, 20.0 * without.mean_sigma);
}

TEST(Convergence, ErrorFallsAsOneOverSqrtSpp) {
  const PaperScene& ps = paper();
  const EnvironmentMap env = load_environment_map(SGB_SCENES_DIR "/kloofendal_overcast_1k.hdr");
  const ReferenceTracer tracer(&ps.scene, env.radiance, 0.0, 1.0, ps.cam);
  const CacheInputs inputs{&ps.scene, &env.radiance, 0.0, 1.0, ps.cam};
  const ReferenceCache cache(cache_dir());
  const ReferenceImage truth = render_cached(tracer, inputs, settings(32, 24, 8192, Mode::Direct, 99), &cache, "convergence-test");
  double truth_var = 0.0;
  for (float v : truth.variance.texels) truth_var += v;
  truth_var /= double(truth.variance.texels.size());

  std::vector<double> log_n, log_mse;
  for (uint32_t spp : {4u, 16u, 64u, 256u}) {
    const ReferenceImage img = tracer.render(settings(32, 24, spp, Mode::Direct, 1000 + spp));
    double mse = 0.0, predicted = 0.0;
    for (size_t i = 0; i < img.radiance.texels.size(); ++i) {
      const double d = double(img.radiance.texels[i]) - truth.radiance.texels[i];
      mse += d * d;
      predicted += img.variance.texels[i];
    }
    mse /= double(img.radiance.texels.size());
    predicted /= double(img.radiance.texels.size());
    // The written variance predicts the error against the truth (the truth's own noise added);
    // at 4 samples the variance estimate itself is too noisy to hold to this.
    if (spp >= 16) {
      EXPECT_NEAR(mse / (predicted + truth_var), 1.0, 0.25) << spp << " spp";
    }
    log_n.push_back(std::log(double(spp)));
    log_mse.push_back(std::log(mse - truth_var));
  }
  // Least-squares slope of log(MSE) against log(spp): -1 for error ~ 1 / sqrt(spp).
  double mx = 0, my = 0;
  for (size_t i = 0; i < log_n.size(); ++i) mx += log_n[i], my += log_mse[i];
  mx /= double(log_n.size()), my /= double(log_n.size());
  double sxy = 0, sxx = 0;
  for (size_t i = 0; i < log_n.size(); ++i) sxy += (log_n[i] - mx) * (log_mse[i] - my), sxx += (log_n[i] - mx) * (log_n[i] - mx);
  EXPECT_NEAR(sxy / sxx, -1.0, 0.1);
}

TEST(Determinism, SameSeedIsBitIdenticalAcrossThreadCountsAndPassSplits) {
  const PaperScene& ps = paper();
  const EnvironmentMap env = load_environment_map(SGB_SCENES_DIR "/rooitou_park_1k.hdr");
  const ReferenceTracer tracer(&ps.scene, env.radiance, 0.0, 1.0, ps.cam);
  ReferenceSettings st = settings(40, 30, 8, Mode::Combined, 42);
  const ReferenceImage a = tracer.render(st);
  const ReferenceImage b = tracer.render(st);
  st.threads = 1;
  const ReferenceImage one_thread = tracer.render(st);
  const auto same = [](const ReferenceImage& x, const ReferenceImage& y) {
    return x.radiance.texels.size() == y.radiance.texels.size() &&
           std::memcmp(x.radiance.texels.data(), y.radiance.texels.data(), x.radiance.texels.size() * 4) == 0 &&
           std::memcmp(x.variance.texels.data(), y.variance.texels.data(), x.variance.texels.size() * 4) == 0;
  };
  EXPECT_TRUE(same(a, b));
  EXPECT_TRUE(same(a, one_thread));
  // The snapshot at 4 samples of an 8-sample render equals a 4-sample render.
  st.threads = 0;
  std::optional<ReferenceImage> snapshot;
  st.snapshots = {4};
  st.on_snapshot = [&](const ReferenceImage& img) { snapshot = img; };
  const ReferenceImage eight = tracer.render(st);
  EXPECT_TRUE(same(eight, a));
  ASSERT_TRUE(snapshot);
  EXPECT_EQ(snapshot->spp, 4u);
  ReferenceSettings four = settings(40, 30, 4, Mode::Combined, 42);
  EXPECT_TRUE(same(*snapshot, tracer.render(four)));
  // Another seed gives another image.
  four.seed = 43;
  EXPECT_FALSE(same(*snapshot, tracer.render(four)));
}

TEST(Determinism, TimeBudgetStopsAtAPassBoundary) {
  const PaperScene& ps = paper();
  const EnvironmentMap env = load_environment_map(SGB_SCENES_DIR "/kloofendal_overcast_1k.hdr");
  const ReferenceTracer tracer(&ps.scene, env.radiance, 0.0, 1.0, ps.cam);
  ReferenceSettings st = settings(32, 24, 0, Mode::Direct, 3);
  st.time_budget_s = 0.2;
  const ReferenceImage img = tracer.render(st);
  EXPECT_GE(img.spp, 1u);
  // The image is the render of that many samples: deterministic whatever the budget cut.
  const ReferenceImage fixed = tracer.render(settings(32, 24, img.spp, Mode::Direct, 3));
  EXPECT_EQ(0, std::memcmp(img.radiance.texels.data(), fixed.radiance.texels.data(), img.radiance.texels.size() * 4));
  st.time_budget_s = 0.0;
  EXPECT_NE(test::thrown_message<InputError>([&] { tracer.render(st); }).find("--spp"), std::string::npos);
}

TEST(Cache, HitsMissesAndRecoversFromDamagedFiles) {
  Scene s;
  s.materials = {test::lambert(0.7f)};
  test::add_square(s, 5.0f, 0.0f, true, 0);
  test::add_sphere(s, {0, 0.5f, 0}, 0.5f, 16, 0);
  test::finish(s);
  const Camera cam = camera({0, 1, 3}, {0, 0.3f, 0}, {0, 1, 0}, 40);
  const ImageF env = test::constant_environment(1.0f);
  const ReferenceTracer tracer(&s, env, 0.0, 1.0, cam);
  const CacheInputs inputs{&s, &env, 0.0, 1.0, cam};
  const fs::path dir = fs::path(SGB_TEST_OUTPUT_DIR) / "reference-cache-test";
  fs::remove_all(dir);
  const ReferenceCache cache(dir.string());
  const ReferenceSettings st = settings(16, 12, 4, Mode::Combined);

  bool hit = true;
  const ReferenceImage first = render_cached(tracer, inputs, st, &cache, "cache-test", &hit);
  EXPECT_FALSE(hit);
  const ReferenceImage second = render_cached(tracer, inputs, st, &cache, "cache-test", &hit);
  EXPECT_TRUE(hit);
  EXPECT_EQ(first.radiance.texels, second.radiance.texels);
  EXPECT_EQ(first.variance.texels, second.variance.texels);
  EXPECT_EQ(second.spp, 4u);

  // Anything that changes the image changes the key.
  const std::string key = cache_key(inputs, st);
  ReferenceSettings other = st;
  other.spp = 8;
  EXPECT_NE(cache_key(inputs, other), key);
  other = st;
  other.mode = Mode::Direct;
  EXPECT_NE(cache_key(inputs, other), key);
  CacheInputs moved = inputs;
  moved.camera.eye.x += 1e-3f;
  EXPECT_NE(cache_key(moved, st), key);
  Scene recoloured = s;
  recoloured.materials[0].base_color.x = 0.71f;
  moved = inputs;
  moved.scene = &recoloured;
  EXPECT_NE(cache_key(moved, st), key);
  other = st;
  other.time_budget_s = 1.0;
  EXPECT_EQ(cache_key(inputs, other), "");  // budgeted renders are not cached

  // A truncated file is reported and rendered again.
  const std::string path = cache.path_for(key, "cache-test");
  fs::resize_file(path, fs::file_size(path) / 2);
  {
    test::WarningCapture warnings;
    render_cached(tracer, inputs, st, &cache, "cache-test", &hit);
    EXPECT_FALSE(hit);
    EXPECT_EQ(warnings.count_containing("cannot be used"), 1u) << warnings.all();
  }
  render_cached(tracer, inputs, st, &cache, "cache-test", &hit);
  EXPECT_TRUE(hit);
  // A file holding another render under this name (a hash collision, or a file copied by hand)
  // is not taken for it.
  fs::copy_file(cache.path_for(key, "cache-test"), cache.path_for(cache_key(inputs, other = settings(16, 12, 8, Mode::Combined)), "cache-test"));
  {
    test::WarningCapture warnings;
    render_cached(tracer, inputs, other, &cache, "cache-test", &hit);
    EXPECT_FALSE(hit);
    EXPECT_EQ(warnings.count_containing("key differs"), 1u) << warnings.all();
  }
  // Garbage is not a reference either.
  { std::ofstream(path, std::ios::binary | std::ios::trunc) << "not an exr"; }
  {
    test::WarningCapture warnings;
    render_cached(tracer, inputs, st, &cache, "cache-test", &hit);
    EXPECT_FALSE(hit);
  }
  // No temporary files are left behind.
  for (const auto& entry : fs::directory_iterator(dir)) EXPECT_EQ(entry.path().extension(), ".exr") << entry.path();
}

TEST(Settings, BadSettingsAreNamed) {
  Scene s;
  test::add_square(s, 1.0f, 0.0f, true, 0);
  test::finish(s);
  const ReferenceTracer tracer(&s, test::constant_environment(1.0f), 0.0, 1.0, Camera{});
  ReferenceSettings st = settings(0, 10, 1, Mode::Direct);
  EXPECT_NE(test::thrown_message<InputError>([&] { tracer.render(st); }).find("image size"), std::string::npos);
  st = settings(4, 4, 1, Mode::Full);
  st.max_depth = 0;
  EXPECT_NE(test::thrown_message<InputError>([&] { tracer.render(st); }).find("max depth"), std::string::npos);
  EXPECT_NE(test::thrown_message<InputError>([] { parse_mode("bounce"); }).find("direct, indirect, combined or full"),
            std::string::npos);
}
