// The bake service with the compute bake (DeviceMapBaker on lavapipe or a GPU, validation on)
// against the same service with the Embree bake: same rays, so the same PCA up to the maps'
// tiny differences (tests/gpu/bake_maps_test.cpp bounds those), and a bake from either serves both
// through the cache.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>

#include <fmt/format.h>

#include "bake/bake_service.h"
#include "core/error.h"
#include "gpu_test_support.h"

using namespace sgb;
namespace fs = std::filesystem;

class BakeServiceGpuTest : public test::GpuTest {};

TEST_F(BakeServiceGpuTest, DeviceBakeMatchesTheEmbreeBakeAndSharesTheCache) {
  const Scene scene = load_gltf(test::scene_file("bunny_low.glb"));
  bake::BakeSettings st;
  st.maps.resolution = 8;
  st.terms = 8;
  st.batch_vertices = 512;
  const bake::BakeOutputs device = bake::run_bake(scene, context.get(), st);
  EXPECT_TRUE(device.device_bake);
  const bool gpu = context->device_info().type != VK_PHYSICAL_DEVICE_TYPE_CPU;
  EXPECT_EQ(device.device_ssdf, gpu) << "the SSDF's auto placement: the device on a GPU, the host on lavapipe";
  st.use_device = false;
  const bake::BakeOutputs cpu = bake::run_bake(scene, context.get(), st);
  EXPECT_FALSE(cpu.device_bake);
  ASSERT_EQ(device.terms, cpu.terms);
  EXPECT_EQ(device.rays, cpu.rays);
  EXPECT_NEAR(device.total_variance, cpu.total_variance, 1e-4 * cpu.total_variance);
  for (uint32_t j = 0; j < device.terms; ++j)
    EXPECT_NEAR(device.eigenvalues[j], cpu.eigenvalues[j], 1e-3 * cpu.eigenvalues[0]) << "eigenvalue " << j;
  double worst_mean = 0.0;
  for (uint32_t t = 0; t < device.texels; ++t) worst_mean = std::max(worst_mean, double(std::abs(device.mean[t] - cpu.mean[t])));
  EXPECT_LT(worst_mean, 1e-4) << "largest difference of the mean maps";
  EXPECT_EQ(std::memcmp(&device.parameters, &cpu.parameters, sizeof(device.parameters)), 0)
      << "the same parameters: the bake's origin is not part of the key";

  // The PCA on the device against the host's, on the same (Embree) maps: eigenvalues, the
  // subspace (through the reconstruction) and the visibility's.
  st.pca = bake::Placement::Device;
  const bake::BakeOutputs dpca = bake::run_bake(scene, context.get(), st);
  EXPECT_TRUE(dpca.device_pca);
  EXPECT_FALSE(cpu.device_pca);
  EXPECT_TRUE(dpca.pca_converged);
  for (uint32_t j = 0; j < cpu.terms; ++j)
    EXPECT_NEAR(dpca.eigenvalues[j], cpu.eigenvalues[j], 1e-4 * cpu.eigenvalues[j] + 1e-7f) << "eigenvalue " << j;
  for (uint32_t j = 0; j < cpu.visibility.terms; ++j)
    EXPECT_NEAR(dpca.visibility.eigenvalues[j], cpu.visibility.eigenvalues[j], 1e-4 * cpu.visibility.eigenvalues[0])
        << "visibility eigenvalue " << j;
  double worst = 0.0;
  for (uint32_t v = 0; v < cpu.vertices; v += 7)
    for (uint32_t t = 0; t < cpu.texels; ++t) {
      double a = cpu.mean[t], b = dpca.mean[t];
      for (uint32_t j = 0; j < cpu.terms; ++j) {
        a += double(cpu.coefficients[v * cpu.terms + j]) * cpu.eigenvectors[j * cpu.texels + t];
        b += double(dpca.coefficients[v * cpu.terms + j]) * dpca.eigenvectors[j * cpu.texels + t];
      }
      worst = std::max(worst, std::abs(a - b));
    }
  EXPECT_LT(worst, 1e-4) << "the two reconstructions of the same maps";
  st.pca = bake::Placement::Auto;

  // The visibility: the device's SSDF (bake-visibility chained after bake-maps) against the host's
  // SSDF of the Embree maps; they differ only where a map texel's hit/miss class differs.
  bake::BakeSettings shard = st;
  shard.maps.resolution = 32;
  shard.vertex_begin = 0;
  shard.vertex_end = 256;
  shard.use_device = true;
  shard.ssdf = bake::Placement::Device;
  const bake::MapShard dev = bake::run_shard(scene, context.get(), shard);
  EXPECT_TRUE(dev.device_bake);
  EXPECT_TRUE(dev.device_ssdf);
  shard.use_device = false;
  EXPECT_THROW(bake::run_shard(scene, context.get(), shard), InputError) << "the device SSDF without the compute bake";
  shard.ssdf = bake::Placement::Auto;
  const bake::MapShard host = bake::run_shard(scene, context.get(), shard);
  EXPECT_FALSE(host.device_ssdf);
  ASSERT_EQ(dev.visibility.size(), host.visibility.size());
  ASSERT_EQ(dev.visibility.size(), 256u * 32u * 32u);
  size_t differ = 0;
  for (size_t i = 0; i < dev.visibility.size(); ++i) differ += std::abs(dev.visibility[i] - host.visibility[i]) > 1e-5f;
  EXPECT_LE(differ, dev.visibility.size() / 1000) << differ << " SSDF texels differ by more than 1e-5 rad";

  const fs::path dir = fs::temp_directory_path() / fmt::format("sgb-bake-service-gpu-test-{}", ::getpid());
  fs::remove_all(dir);
  const bake::BakeCache cache(dir.string());
  bool hit = true;
  st.use_device = true;
  bake::load_or_bake(cache, scene, context.get(), st, {}, &hit);
  EXPECT_FALSE(hit);
  st.use_device = false;
  bake::load_or_bake(cache, scene, nullptr, st, {}, &hit);
  EXPECT_TRUE(hit) << "an Embree run is answered by the device bake's entry";
  fs::remove_all(dir);
}
