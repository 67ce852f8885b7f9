// The compute bake of the distance maps (bake/device_bake.h) against the Embree bake of the same
// rays (bake/cpu_bake.h), before any compression: the check is a median relative distance
// error <= 1e-4, >= 99.9% of texels within 1%, and misses that agree.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "bake/cpu_bake.h"
#include "bake/device_bake.h"
#include "frame/device_scene.h"
#include "gpu_test_support.h"
#include "passes/copy_passes.h"
#include "scene/bvh.h"
#include "shared/hemisphere.h"
#include "support/closed_box.h"

namespace sgb {
namespace {

using test::GpuTest;

class BakeMapsTest : public GpuTest {
 protected:
  void check_against_embree(const BvhBuildOptions& bvh_options);
};

// The bake's own BVH (leaves of triangle pairs) and one of single triangles: bake-maps traces both.
TEST_F(BakeMapsTest, MatchesTheEmbreeBakeOnThePaperScene) { check_against_embree(bake::bake_bvh_options()); }

TEST_F(BakeMapsTest, MatchesTheEmbreeBakeOnThePaperSceneWithoutTrianglePairs) {
  BvhBuildOptions o = bake::bake_bvh_options();
  o.triangle_pairs = false;
  o.max_leaf_size = 4;
  check_against_embree(o);
}

void BakeMapsTest::check_against_embree(const BvhBuildOptions& bvh_options) {
  const Scene scene = load_gltf(test::scene_file("paper_scene.glb"));
  const Bvh bvh = build_bvh(scene.positions, scene.triangles, bvh_options);
  ASSERT_EQ(bvh.triangle_pairs, bvh_options.triangle_pairs);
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
  // Rays whose traversal stack outgrew the registers were traced again (bake-maps-retrace: the
  // siblings they dropped, or all of it with the full stack); they are part of the comparison
  // above (with the dropped siblings left out, 54 hit/miss disagreements), and none may keep the
  // trace's marker (a negative value).
  std::printf("bake-maps: %llu of %zu rays retraced\n", (unsigned long long)retraced, gpu_maps.size());
  EXPECT_GT(retraced, gpu_maps.size() / 1000) << "the paper scene has rays that outgrow the register stack";
  EXPECT_TRUE(std::none_of(gpu_maps.begin(), gpu_maps.end(), [](float y) { return y < 0.0f; }));
  EXPECT_LE(median, 1e-4);
  EXPECT_GE(within, 0.999);
  // A ray through an edge may hit or pass on either side: allow a handful, not a pattern.
  EXPECT_LE(miss_disagree, gpu_maps.size() / 10000 + 2);
}

// Watertight pairs: from the centre of a closed box's floor every ray hits a wall, also the rays
// through the diagonals that each face's two triangles share (the texels on the map's diagonals
// run along x = z, and so does the ceiling's diagonal), whose edge function a pair computes once.
TEST_F(BakeMapsTest, NoRayLeavesAClosedBoxThroughAPairsSharedEdge) {
  const Scene scene = test::closed_box();
  const Bvh bvh = build_bvh(scene.positions, scene.triangles, bake::bake_bvh_options());
  ASSERT_TRUE(bvh.triangle_pairs);
  ASSERT_EQ(bvh.stats.triangle_references, bvh.stats.pair_references * 2) << "every face's two triangles pair";
  const EmbreeScene embree(scene.positions, scene.triangles);
  bake::DeviceMapBaker baker(*context, scene, bvh);
  for (uint32_t r : {64u, 96u, 128u}) {
    bake::MapBakeSettings st;
    st.resolution = r;
    st.distance_scale = 0.5f;
    std::vector<float> maps(size_t(r) * r), embree_maps(maps.size());
    baker.bake(st, 4, 1, maps);  // vertex 4: the floor's centre, normal +Y
    bake::bake_maps_embree(scene, embree, st, 4, 1, embree_maps);
    uint32_t misses = 0, differ = 0;
    for (size_t x = 0; x < maps.size(); ++x) {
      misses += maps[x] == 0.0f;
      differ += std::abs(maps[x] - embree_maps[x]) > 1e-5f * embree_maps[x];
    }
    EXPECT_EQ(misses, 0u) << "R " << r << ": rays left the closed box";
    EXPECT_EQ(differ, 0u) << "R " << r << ": texels away from Embree's distance";
  }
}

TEST_F(BakeMapsTest, BatchingDoesNotChangeTheMaps) {
  const Scene scene = load_gltf(test::scene_file("bunny_low.glb"));
  const Bvh bvh = build_bvh(scene.positions, scene.triangles, bake::bake_bvh_options());
  bake::MapBakeSettings st;
  st.resolution = 20;  // not a multiple of the 8x8 tile
  const uint32_t count = 37;
  std::vector<float> whole(count * 400), batched(count * 400);
  bake::DeviceMapBaker baker(*context, scene, bvh);
  const auto a = baker.bake(st, 100, count, whole);
  // 3 rows a batch: each row takes 400 floats of maps, 400 entries of the retrace list and the
  // masks of its 5 x 10 mask tiles (4 x 2 texels), a uvec2 each.
  const auto b = baker.bake(st, 100, count, batched, 3 * (2 * 400 * sizeof(float) + 5 * 10 * 8));
  EXPECT_EQ(a.batches, 1u);
  EXPECT_EQ(b.batches, 13u);
  EXPECT_EQ(whole, batched);
  EXPECT_TRUE(std::any_of(whole.begin(), whole.end(), [](float y) { return y > 0.0f; }));
}

// A baker that changes map resolution replaces only what depends on it (the tiles' cones): its
// maps at each resolution are a fresh baker's.
TEST_F(BakeMapsTest, AnotherResolutionOnTheSameBakerGivesAFreshBakersMaps) {
  const Scene scene = load_gltf(test::scene_file("bunny_low.glb"));
  const Bvh bvh = build_bvh(scene.positions, scene.triangles, bake::bake_bvh_options());
  const uint32_t count = 16;
  bake::DeviceMapBaker reused(*context, scene, bvh);
  for (uint32_t r : {20u, 32u, 20u}) {
    bake::MapBakeSettings st;
    st.resolution = r;
    std::vector<float> again(size_t(count) * r * r), fresh(again.size());
    reused.bake(st, 200, count, again);
    bake::DeviceMapBaker(*context, scene, bvh).bake(st, 200, count, fresh);
    EXPECT_EQ(again, fresh) << "R " << r;
    EXPECT_TRUE(std::any_of(again.begin(), again.end(), [](float y) { return y > 0.0f; })) << "R " << r;
  }
}

// bake_tile_cones: every texel direction of a mask tile lies inside its cone, and the cones are not
// much wider than the tiles (a 4 x 2 tile of a 128 x 128 map spans a few degrees).
TEST(BakeTileCones, HoldEveryDirectionOfTheirTile) {
  for (uint32_t r : {20u, 32u, 128u}) {
    const std::vector<gpu::BakeTileCone> cones = bake::bake_tile_cones(r);
    const glm::uvec2 side = bake::bake_mask_tiles(r);
    ASSERT_EQ(side, glm::uvec2((r + SGB_BAKE_MASK_TILE_W - 1) / SGB_BAKE_MASK_TILE_W, (r + SGB_BAKE_MASK_TILE_H - 1) / SGB_BAKE_MASK_TILE_H));
    ASSERT_EQ(cones.size(), size_t(side.x) * side.y);
    double widest = 0.0;
    for (uint32_t j = 0; j < r; ++j)
      for (uint32_t i = 0; i < r; ++i) {
        const gpu::BakeTileCone& c = cones[(j / SGB_BAKE_MASK_TILE_H) * side.x + i / SGB_BAKE_MASK_TILE_W];
        const glm::vec3 d = gpu::sgb_hemisphere_direction(glm::vec2((float(i) + 0.5f) / float(r), (float(j) + 0.5f) / float(r)));
        const double cos_d = glm::dot(glm::dvec3(d), glm::dvec3(c.axis_cos)) / glm::length(glm::dvec3(d));
        EXPECT_GT(cos_d, double(c.axis_cos.w)) << "R " << r << ", texel " << i << ", " << j;
        widest = std::max(widest, std::acos(double(c.axis_cos.w)));
      }
    EXPECT_LT(widest, (r == 128 ? 4.0 : 25.0) * 3.14159 / 180.0) << "R " << r;  // measured: 3.0, 16.8 (R 20)
  }
}

// bake-tile-masks drops only path records that no ray of the tile can meet: for paper-scene
// vertices, every record whose box (decoded as the shaders decode it) one of a mask tile's 8 rays
// enters is in the tile's mask. (A dropped record that a ray needed would lose its hits; the maps
// tests above would then fail too, but only where that record held the nearest surface.)
TEST_F(BakeMapsTest, TileMasksKeepEveryRecordATilesRaysMeet) {
  const Scene scene = load_gltf(test::scene_file("paper_scene.glb"));
  const Bvh bvh = build_bvh(scene.positions, scene.triangles, bake::bake_bvh_options());
  vk::Allocator allocator(*context);
  vk::PipelineCache pipelines(*context);
  graph::GraphExecutor executor(*context, allocator, pipelines);
  Scene origins = scene;
  origins.positions = bake::bake_origins(scene, bake::default_normal_offset(scene));
  const DeviceScene device_scene(executor, origins, bvh);
  const uint32_t r = 32, first = 1000, count = 64;
  const glm::uvec2 side = bake::bake_mask_tiles(r);
  const uint32_t tiles = side.x * side.y;
  const bake::BakeMapsTableBuffers table_buffers(executor, bvh, origins.positions, r);
  const std::vector<gpu::BvhChild> path_texels = bvh_origin_path_texels(bvh, origins.positions);  // what it uploaded
  gpu::BakeMapsParams mp{};
  mp.first_vertex = first;
  mp.vertex_count = count;
  mp.resolution = r;
  mp.tiles_per_side = r / SGB_BAKE_MAPS_TILE;
  mp.distance_scale = bake::default_distance_scale(scene);
  graph::Graph g;
  const passes::SceneBuffers buffers = device_scene.import(g);
  const bake::BakeMapsOutput out = bake::add_bake_maps_pass(g, buffers, table_buffers.import(g), mp);
  const graph::BufferHandle back = passes::add_buffer_readback_pass(g, "readback-masks", out.tile_masks);
  executor.execute(g);
  std::vector<glm::uvec2> masks(size_t(count) * tiles);
  std::memcpy(masks.data(), executor.mapped(g, back), masks.size() * sizeof(masks[0]));
  uint64_t records = 0, kept = 0, needed = 0;
  for (uint32_t row = 0; row < count; ++row) {
    const uint32_t v = first + row;
    const glm::dvec3 o(origins.positions[v]);
    const glm::mat3 frame = gpu::sgb_vertex_frame(scene.normals[v]);
    const gpu::BvhChild head = path_texels[v];
    for (uint32_t tile = 0; tile < tiles; ++tile) {
      const glm::uvec2 mask = masks[size_t(row) * tiles + tile];
      for (uint32_t k = 0; k < head.lo_z_hi_x; ++k) {
        glm::vec3 lo, hi;
        bvh_child_bounds(bvh.header, path_texels[head.lo_xy + k], lo, hi);
        bool met = false;
        const uint32_t i0 = (tile % side.x) * SGB_BAKE_MASK_TILE_W, j0 = (tile / side.x) * SGB_BAKE_MASK_TILE_H;
        for (uint32_t j = j0; j < j0 + SGB_BAKE_MASK_TILE_H && !met; ++j)
          for (uint32_t i = i0; i < i0 + SGB_BAKE_MASK_TILE_W && !met; ++i) {
            const glm::dvec3 d(frame * gpu::sgb_hemisphere_direction(glm::vec2((i + 0.5f) / r, (j + 0.5f) / r)));
            double enter = 0.0, leave = 1e300;
            for (int a = 0; a < 3; ++a) {
              const double t0 = (double(lo[a]) - o[a]) / d[a], t1 = (double(hi[a]) - o[a]) / d[a];
              enter = std::max(enter, std::min(t0, t1));
              leave = std::min(leave, std::max(t0, t1));
            }
            met = enter <= leave * (1.0 + 1e-9);
          }
        const bool bit = ((k < 32 ? mask.x >> k : mask.y >> (k - 32)) & 1u) != 0u;
        ++records;
        kept += bit;
        needed += met;
        EXPECT_TRUE(bit || !met) << "vertex " << v << ", tile " << tile << ", record " << k;
      }
    }
  }
  std::printf("bake-tile-masks: %.2f path records per tile, the masks keep %.2f, the rays meet %.2f\n",
              double(records) / (count * tiles), double(kept) / (count * tiles), double(needed) / (count * tiles));
  EXPECT_LT(kept, records) << "the masks drop records";
}

}  // namespace
}  // namespace sgb
