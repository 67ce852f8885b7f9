// The SSDF on the device (bake/device_visibility.h) against the host's (bake/visibility.h,
// itself checked against the brute force in tests/bake/visibility_test.cpp): chained after
// bake-maps in one graph on the bunny, and from host maps in several batches on synthetic maps
// (random blobs, a wall, one-class maps, a checkerboard: the longest boundary, several chunks).
// The bound is 1e-5 rad: the device computes the texel directions itself, so on a GPU that rounds
// them differently its dot products may differ from the host's by a few float roundings (1e-7 in
// a cosine is 3e-6 rad at the smallest angle of R_v = 64). On lavapipe they agree bit for bit.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <numbers>
#include <random>

#include "bake/cpu_bake.h"
#include "bake/device_bake.h"
#include "bake/device_visibility.h"
#include "bake/visibility.h"
#include "frame/device_scene.h"
#include "gpu_test_support.h"
#include "passes/copy_passes.h"
#include "scene/bvh.h"
#include "shared/hemisphere.h"

namespace sgb {
namespace {

using test::GpuTest;

constexpr double kBound = 1e-5;

struct Difference {
  double worst = 0.0;
  uint64_t sign_mismatches = 0;
};

Difference compare(std::span<const float> device, std::span<const float> host) {
  Difference d;
  for (size_t t = 0; t < host.size(); ++t) {
    d.worst = std::max(d.worst, double(std::abs(device[t] - host[t])));
    d.sign_mismatches += std::signbit(device[t]) != std::signbit(host[t]);
  }
  return d;
}

// One R x R map: 0 (a miss) inside the union of random caps, a random encoded hit elsewhere.
void blob_map(uint32_t r, uint32_t caps, std::mt19937& rng, std::span<float> map) {
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<glm::vec3> centres;
  std::vector<float> cosines;
  for (uint32_t k = 0; k < caps; ++k) {
    centres.push_back(gpu::sgb_hemisphere_direction(glm::vec2(u(rng), u(rng))));
    cosines.push_back(std::cos(0.1f + 0.6f * u(rng)));
  }
  for (uint32_t j = 0; j < r; ++j)
    for (uint32_t i = 0; i < r; ++i) {
      const glm::vec3 d = gpu::sgb_hemisphere_direction(glm::vec2((i + 0.5f) / r, (j + 0.5f) / r));
      bool sky = false;
      for (uint32_t k = 0; k < caps; ++k) sky = sky || glm::dot(d, centres[k]) > cosines[k];
      map[j * r + i] = sky ? 0.0f : 0.05f + 0.9f * u(rng);
    }
}

// Synthetic rows at R: blobs with 1..4 and 6 caps, tilted walls, all sky, all hit, checkerboards of
// 1, 2, 4 and 8 texel cells (at the R_v of a cell, the longest boundary there is).
std::vector<float> synthetic_maps(uint32_t r, uint32_t rows) {
  std::mt19937 rng(11);
  std::vector<float> maps(size_t(rows) * r * r);
  for (uint32_t v = 0; v < rows; ++v) {
    const std::span<float> map = std::span<float>(maps).subspan(size_t(v) * r * r, size_t(r) * r);
    switch (v % 5) {
      case 0: blob_map(r, 1 + v % 4, rng, map); break;
      case 1:
        for (uint32_t j = 0; j < r; ++j)
          for (uint32_t i = 0; i < r; ++i) {
            const glm::vec3 d = gpu::sgb_hemisphere_direction(glm::vec2((i + 0.5f) / r, (j + 0.5f) / r));
            map[j * r + i] = 0.6f * d.x + 0.8f * d.y - 0.3f * float(v % 3) < 0.0f ? 0.0f : 0.5f;
          }
        break;
      case 2: std::fill(map.begin(), map.end(), v % 2 ? 0.0f : 0.7f); break;
      case 3: {
        const uint32_t cell = 1u << (v / 5 % 4);
        for (uint32_t j = 0; j < r; ++j)
          for (uint32_t i = 0; i < r; ++i) map[j * r + i] = (i / cell + j / cell) % 2 ? 0.0f : 0.3f;
        break;
      }
      default: blob_map(r, 6, rng, map); break;
    }
  }
  return maps;
}

class BakeVisibilityTest : public GpuTest {};

TEST_F(BakeVisibilityTest, ChainedAfterBakeMapsMatchesTheHostOnTheBunny) {
  const Scene scene = load_gltf(test::scene_file("bunny_low.glb"));
  const Bvh bvh = build_bvh(scene.positions, scene.triangles, bake::bake_bvh_options());
  vk::Allocator allocator(*context);
  vk::PipelineCache pipelines(*context);
  graph::GraphExecutor executor(*context, allocator, pipelines);
  Scene origins = scene;  // the bake-maps kernel reads its ray origins from the vertex buffer
  origins.positions = bake::bake_origins(scene, bake::default_normal_offset(scene));
  const DeviceScene device_scene(executor, origins, bvh);
  const uint32_t r = 128, first = 300, count = 40;
  const bake::BakeMapsTableBuffers table_buffers(executor, bvh, origins.positions, r);
  gpu::BakeMapsParams mp{};
  mp.first_vertex = first;
  mp.vertex_count = count;
  mp.resolution = r;
  mp.tiles_per_side = r / SGB_BAKE_MAPS_TILE;
  mp.distance_scale = bake::default_distance_scale(scene);
  // One graph per R_v: bake-maps, bake-visibility on its output, and both read back, so that the
  // host computes its SSDF from exactly the device's maps.
  for (uint32_t rv : {32u, 64u}) {
    graph::Graph g;
    const passes::SceneBuffers buffers = device_scene.import(g);
    const graph::BufferHandle maps = bake::add_bake_maps_pass(g, buffers, table_buffers.import(g), mp).maps;
    const graph::BufferHandle ssdf = bake::add_bake_visibility_pass(g, maps, bake::bake_visibility_params(count, r, rv));
    const graph::BufferHandle maps_back = passes::add_buffer_readback_pass(g, "readback-maps", maps);
    const graph::BufferHandle ssdf_back = passes::add_buffer_readback_pass(g, "readback-ssdf", ssdf);
    executor.execute(g);
    std::vector<float> device_maps(size_t(count) * r * r), device(size_t(count) * rv * rv), host(device.size());
    std::memcpy(device_maps.data(), executor.mapped(g, maps_back), device_maps.size() * sizeof(float));
    std::memcpy(device.data(), executor.mapped(g, ssdf_back), device.size() * sizeof(float));
    const auto stats = bake::ssdf_from_maps(device_maps, count, r, rv, host);
    const Difference d = compare(device, host);
    std::printf("bake-visibility after bake-maps, bunny vertices %u..%u, R = %u, R_v = %u: worst %.3g rad, %llu sign "
                "mismatches; %.1f%% visible, mean boundary %.1f texels\n",
                first, first + count, r, rv, d.worst, (unsigned long long)d.sign_mismatches,
                100.0 * double(stats.visible) / double(device.size()), double(stats.boundary) / count);
    EXPECT_LE(d.worst, kBound) << "R_v = " << rv;
    EXPECT_EQ(d.sign_mismatches, 0u) << "R_v = " << rv;
    EXPECT_GT(stats.boundary, 10u * count) << "the bunny's maps have boundaries";
    EXPECT_GT(stats.visible, device.size() / 10) << "and sky";
  }
}

TEST_F(BakeVisibilityTest, HostMapsInSeveralBatchesMatchTheHost) {
  bake::DeviceVisibilityBaker baker(*context);
  // R = 64 down to R_v = 64 (the mask is the map; the checkerboard of 1-texel cells has 4096
  // boundary texels: 8 chunks), 32 and 16; R = 20 down to 20, 10 and 5 (texel counts that are no
  // multiple of 32 or of the group). 23 rows in one batch, then in 5 batches of at most 5.
  for (uint32_t r : {64u, 20u}) {
    const uint32_t rows = 23;
    const std::vector<float> maps = synthetic_maps(r, rows);
    for (uint32_t rv : r == 64 ? std::vector<uint32_t>{64, 32, 16} : std::vector<uint32_t>{20, 10, 5}) {
      std::vector<float> whole(size_t(rows) * rv * rv), batched(whole.size()), host(whole.size());
      const auto a = baker.run(maps, rows, r, rv, whole);
      const auto b = baker.run(maps, rows, r, rv, batched, 5 * uint64_t(r) * r * sizeof(float));
      bake::ssdf_from_maps(maps, rows, r, rv, host);
      EXPECT_EQ(a.batches, 1u);
      EXPECT_EQ(b.batches, 5u);
      EXPECT_EQ(whole, batched) << "R = " << r << ", R_v = " << rv << ": batching changed the SSDF";
      const Difference d = compare(whole, host);
      std::printf("bake-visibility from host maps, R = %u, R_v = %u, %u rows: worst %.3g rad, %llu sign mismatches, "
                  "%.3f ms on the device\n",
                  r, rv, rows, d.worst, (unsigned long long)d.sign_mismatches, a.gpu_ms);
      EXPECT_LE(d.worst, kBound) << "R = " << r << ", R_v = " << rv;
      EXPECT_EQ(d.sign_mismatches, 0u) << "R = " << r << ", R_v = " << rv;
      // One-class rows: exactly +-pi.
      EXPECT_EQ(whole[size_t(2) * rv * rv], -float(std::numbers::pi));
      EXPECT_EQ(whole[size_t(7) * rv * rv], float(std::numbers::pi));
    }
  }
}

TEST_F(BakeVisibilityTest, BadArgumentsAreErrors) {
  bake::DeviceVisibilityBaker baker(*context);
  std::vector<float> maps(2 * 128 * 128, 0.0f), out(2 * 32 * 32), full(maps.size());
  EXPECT_THROW(baker.run(maps, 2, 128, 128, full), InputError);  // above 64
  EXPECT_THROW(baker.run(maps, 2, 128, 48, out), InputError);  // not a divisor
  EXPECT_THROW(baker.run(maps, 2, 128, 0, out), InputError);
  EXPECT_THROW(baker.run(maps, 3, 128, 32, out), Error);        // wrong sizes
  EXPECT_THROW(baker.run(maps, 2, 128, 32, out, 1000), Error);  // a budget below one map
  try {
    baker.run(maps, 2, 128, 128, full);
    ADD_FAILURE() << "R_v = 128 on the device was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("visibility resolution 128 is above the device pass's 64"), std::string::npos)
        << e.what();
  }
  // A maps buffer too small for the rows the parameters name.
  graph::Graph g;
  vk::Allocator allocator(*context);
  vk::Buffer staging(*context, allocator, 1024, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, vk::MemoryUsage::Upload, "small");
  graph::ImportedPhysical physical{&staging, nullptr, graph::Access::HostWrite};
  const graph::BufferHandle small = g.import("small", graph::BufferDesc{1024, true}, &physical, graph::Access::HostWrite);
  EXPECT_THROW(bake::add_bake_visibility_pass(g, small, bake::bake_visibility_params(4, 32, 16)), Error);
}

}  // namespace
}  // namespace sgb
