// The compute bake of the distance maps (bake/device_bake.h) against the Embree bake of the same
// rays (bake/cpu_bake.h), before any compression: the check is a median relative distance
// error <= 1e-4, >= 99.9% of texels within 1%, and misses that agree.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "bake/cpu_bake.h"
#include "bake/device_bake.h"
#include "gpu_test_support.h"
#include "scene/bvh.h"
#include "shared/hemisphere.h"

namespace sgb {
namespace {

using test::GpuTest;

class BakeMapsTest : public GpuTest {};

TEST_F(BakeMapsTest, MatchesTheEmbreeBakeOnThePaperScene) {
  const Scene scene = load_gltf(test::scene_file("paper_scene.glb"));
  const Bvh bvh = build_bvh(scene.positions, scene.triangles);
  const EmbreeScene embree(scene.positions, scene.triangles);
  bake::MapBakeSettings st;
  st.resolution = 32;
  // Vertices spread over the whole scene (dragon, floor, box), one at a time, and those that lie on
  // the floor's plane with a sideways normal (the box's bottom edge, the dragon's feet): their ray
  // origins need the step into their own face (bake_origins), or the two bakes disagree there.
  std::vector<uint32_t> chosen;
  const uint32_t spread = 96;
  for (uint32_t k = 0; k < spread; ++k) chosen.push_back(k * (uint32_t(scene.positions.size()) / spread));
  uint32_t on_floor = 0;
  for (uint32_t v = 0; v < scene.positions.size() && on_floor < 24; ++v)
    if (std::abs(scene.positions[v].y) < 1e-6f && std::abs(scene.normals[v].y) < 0.5f) chosen.push_back(v), ++on_floor;
  ASSERT_GE(on_floor, 8u) << "the paper scene has vertices on the floor with sideways normals";
  const uint32_t count = uint32_t(chosen.size());
  const size_t texels = 32 * 32;
  std::vector<float> gpu_maps(count * texels), cpu_maps(count * texels);
  bake::DeviceMapBaker baker(*context, scene, bvh);
  std::vector<float> one(texels);
  uint64_t retraced = 0;
  for (uint32_t k = 0; k < count; ++k) {
    retraced += baker.bake(st, chosen[k], 1, one).retraced_rays;
    std::copy(one.begin(), one.end(), gpu_maps.begin() + k * texels);
    bake::bake_maps_embree(scene, embree, st, chosen[k], 1, std::span<float>(cpu_maps).subspan(k * texels, texels));
  }
  const float scale = bake::default_distance_scale(scene);
  std::vector<double> rel;
  uint32_t miss_disagree = 0, misses = 0;
  for (size_t x = 0; x < gpu_maps.size(); ++x) {
    const bool gm = gpu_maps[x] == 0.0f, cm = cpu_maps[x] == 0.0f;
    misses += cm;
    if (gm != cm) {
      ++miss_disagree;
      continue;
    }
    if (cm) continue;
    const double dg = gpu::sgb_decode_distance(gpu_maps[x], scale, 0.0f), dc = gpu::sgb_decode_distance(cpu_maps[x], scale, 0.0f);
    rel.push_back(std::abs(dg - dc) / std::max(dc, 1e-6));
  }
  std::sort(rel.begin(), rel.end());
  const double median = rel[rel.size() / 2];
  const double within = double(std::lower_bound(rel.begin(), rel.end(), 0.01) - rel.begin()) / double(rel.size());
  std::printf("bake-maps vs Embree: %zu texels, %u misses, %u miss disagreements, median relative error %.3g, "
              "%.4f%% within 1%%, worst %.3g\n",
              gpu_maps.size(), misses, miss_disagree, median, 100.0 * within, rel.back());
  EXPECT_GT(misses, gpu_maps.size() / 10) << "the sky is visible from most vertices";
  // Rays whose traversal stack outgrew the registers were traced again (bake-maps-retrace); they
  // are part of the comparison above, and none may keep the trace's marker (a negative value).
  std::printf("bake-maps: %llu of %zu rays retraced with the full stack\n", (unsigned long long)retraced, gpu_maps.size());
  EXPECT_GT(retraced, gpu_maps.size() / 1000) << "the paper scene has rays that need the full stack";
  EXPECT_TRUE(std::none_of(gpu_maps.begin(), gpu_maps.end(), [](float y) { return y < 0.0f; }));
  EXPECT_LE(median, 1e-4);
  EXPECT_GE(within, 0.999);
  // A ray through an edge may hit or pass on either side: allow a handful, not a pattern.
  EXPECT_LE(miss_disagree, gpu_maps.size() / 10000 + 2);
}

TEST_F(BakeMapsTest, BatchingDoesNotChangeTheMaps) {
  const Scene scene = load_gltf(test::scene_file("bunny_low.glb"));
  const Bvh bvh = build_bvh(scene.positions, scene.triangles);
  bake::MapBakeSettings st;
  st.resolution = 20;  // not a multiple of the 8x8 tile
  const uint32_t count = 37;
  std::vector<float> whole(count * 400), batched(count * 400);
  bake::DeviceMapBaker baker(*context, scene, bvh);
  const auto a = baker.bake(st, 100, count, whole);
  // 3 rows a batch: each row takes 400 floats of maps and 400 entries of the retrace list.
  const auto b = baker.bake(st, 100, count, batched, 3 * 2 * 400 * sizeof(float));
  EXPECT_EQ(a.batches, 1u);
  EXPECT_EQ(b.batches, 13u);
  EXPECT_EQ(whole, batched);
  EXPECT_TRUE(std::any_of(whole.begin(), whole.end(), [](float y) { return y > 0.0f; }));
}

}  // namespace
}  // namespace sgb
