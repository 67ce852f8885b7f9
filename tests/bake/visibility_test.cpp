// The SSDF (bake/visibility.h): the brute-force reference against a closed form (a vertex on the
// floor next to an infinite wall sees the sky on one side of a great circle, so its SSDF is the
// signed angle to that circle); the boundary-texel property the fast SSDF rests on, checked on
// every pair of texels; the fast SSDF against the reference on synthetic and baked masks; the
// mask's downsampling; the shared angle function; bad arguments.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "bake/cpu_bake.h"
#include "bake/visibility.h"
#include "core/error.h"
#include "scene/scene.h"
#include "shared/bake_visibility.h"
#include "shared/hemisphere.h"

using namespace sgb;

namespace {

glm::vec3 texel_direction(uint32_t i, uint32_t j, uint32_t r) {
  return gpu::sgb_hemisphere_direction(glm::vec2((i + 0.5f) / r, (j + 0.5f) / r));
}

// A mask as the reference's input: visible = a miss (0), occluded = any hit.
std::vector<float> as_map(const std::vector<uint8_t>& mask) {
  std::vector<float> map(mask.size());
  for (size_t t = 0; t < mask.size(); ++t) map[t] = mask[t] ? 0.0f : 0.5f;
  return map;
}

// Visible inside the union of `caps` random spherical caps (random blobs of sky).
std::vector<uint8_t> blob_mask(uint32_t r, uint32_t caps, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<glm::vec3> centres;
  std::vector<float> cosines;
  for (uint32_t k = 0; k < caps; ++k) {
    centres.push_back(gpu::sgb_hemisphere_direction(glm::vec2(u(rng), u(rng))));
    cosines.push_back(std::cos(0.1f + 0.5f * u(rng)));
  }
  std::vector<uint8_t> mask(size_t(r) * r, 0);
  for (uint32_t j = 0; j < r; ++j)
    for (uint32_t i = 0; i < r; ++i)
      for (uint32_t k = 0; k < caps; ++k)
        if (glm::dot(texel_direction(i, j, r), centres[k]) > cosines[k]) mask[size_t(j) * r + i] = 1;
  return mask;
}

struct Agreement {
  double worst = 0.0;
  uint32_t sign_mismatches = 0;
};

// The fast SSDF against ssdf_from_map on the same mask, texel by texel.
Agreement compare_with_reference(const std::vector<uint8_t>& mask, uint32_t r) {
  const std::vector<float> fast = bake::ssdf_from_mask(mask, r);
  const std::vector<float> ref = bake::ssdf_from_map(as_map(mask), r);
  Agreement a;
  for (size_t t = 0; t < mask.size(); ++t) {
    a.worst = std::max(a.worst, double(std::abs(fast[t] - ref[t])));
    // The sign is the class (a texel next to the boundary has SSDF 0, signed).
    a.sign_mismatches += std::signbit(fast[t]) != std::signbit(ref[t]) || std::signbit(fast[t]) == (mask[t] != 0);
  }
  return a;
}

// The reference takes the angle of the largest dot product in double, the fast SSDF with
// sgb_ssdf_angle (within 4e-7 rad of it, SsdfAngle below) of the same dot product (the same
// float, bit for bit: same products, same order, no FMA), then each subtracts half a spacing
// and rounds.
constexpr double kAgreement = 1e-6;

}  // namespace

TEST(Ssdf, WallHalfSpaceGivesTheSignedAngleToItsGreatCircle) {
  // Vertex 0 at the origin, normal +Y, on a small floor triangle; a wall x = 0.5, 2000 wide:
  // every direction with d.x > 0 hits it (up to the wall's finite size: 2.5e-4 rad), so the
  // visible set is d.x < 0 and the boundary is the great circle d.x = 0.
  Scene s;
  s.positions = {{0, 0, 0}, {-0.1f, 0, 0.1f}, {0.1f, 0, 0.1f}, {0.5f, -1000, -1000}, {0.5f, 1000, -1000},
                 {0.5f, 1000, 1000}, {0.5f, -1000, 1000}};
  s.normals = {{0, 1, 0}, {0, 1, 0}, {0, 1, 0}, {-1, 0, 0}, {-1, 0, 0}, {-1, 0, 0}, {-1, 0, 0}};
  s.triangles = {{0, 1, 2}, {3, 4, 5}, {3, 5, 6}};
  s.materials = {Material{}};
  s.triangle_materials = {0, 0, 0};
  s.bounds_min = glm::vec3(-0.1f, -1000, -1000);
  s.bounds_max = glm::vec3(0.5f, 1000, 1000);
  const EmbreeScene embree(s.positions, s.triangles);
  const uint32_t r = 32;
  bake::MapBakeSettings st;
  st.resolution = r;
  st.normal_offset = 1e-5f;
  std::vector<float> map(r * r);
  bake::bake_maps_embree(s, embree, st, 0, 1, map);
  const std::vector<float> ssdf = bake::ssdf_from_map(map, r);
  const glm::mat3 frame = gpu::sgb_vertex_frame(glm::vec3(0, 1, 0));
  const double spacing = std::sqrt(2.0 * std::numbers::pi / (r * r));
  double worst = 0.0;
  uint32_t visible = 0;
  for (uint32_t j = 0; j < r; ++j)
    for (uint32_t i = 0; i < r; ++i) {
      const glm::vec3 d = frame * texel_direction(i, j, r);
      const double expected = -std::asin(double(d.x));  // positive where d.x < 0: visible
      const float got = ssdf[j * r + i];
      ASSERT_EQ(got > 0.0f, d.x < 0.0f) << "texel " << i << "," << j << ": the sign is the class";
      visible += got > 0.0f;
      worst = std::max(worst, std::abs(got - expected));
    }
  // Quantised to texels: within one texel spacing of the exact angle.
  EXPECT_LT(worst, spacing) << "spacing " << spacing;
  EXPECT_GT(visible, r * r / 3);
  EXPECT_LT(visible, 2 * r * r / 3);
  // The fast SSDF of the same map at full resolution is the reference's.
  const std::vector<float> fast = bake::ssdf_from_mask(bake::visibility_mask(map, r, r), r);
  for (size_t t = 0; t < fast.size(); ++t) ASSERT_NEAR(fast[t], ssdf[t], kAgreement) << "texel " << t;
}

TEST(Ssdf, OneClassMapsAreFullyVisibleOrOccluded) {
  const std::vector<float> sky(64, 0.0f), closed(64, 0.5f);
  for (float v : bake::ssdf_from_map(sky, 8)) EXPECT_FLOAT_EQ(v, float(std::numbers::pi));
  for (float v : bake::ssdf_from_map(closed, 8)) EXPECT_FLOAT_EQ(v, -float(std::numbers::pi));
  for (float v : bake::ssdf_from_mask(std::vector<uint8_t>(64, 1), 8)) EXPECT_EQ(v, float(std::numbers::pi));
  for (float v : bake::ssdf_from_mask(std::vector<uint8_t>(64, 0), 8)) EXPECT_EQ(v, -float(std::numbers::pi));
}

// The fast SSDF's premise (bake/visibility.h): for every pair of texels x != y, some 8-neighbour
// of y is strictly nearer to x than y, so the nearest texel of a class is one of its boundary
// texels. With 4-neighbours it fails, only for y on a diagonal of the square (the concentric
// mapping's folds): the reason the boundary takes 8-neighbours.
TEST(SsdfBoundary, EveryTexelHasAnEightNeighbourNearerToAnyOtherTexel) {
  for (uint32_t r : {2u, 3u, 5u, 8u, 17u, 32u, 64u}) {
    const size_t texels = size_t(r) * r;
    std::vector<glm::vec3> d(texels);
    for (uint32_t j = 0; j < r; ++j)
      for (uint32_t i = 0; i < r; ++i) d[size_t(j) * r + i] = texel_direction(i, j, r);
    uint64_t fail8 = 0, fail4 = 0, fail4_off_diagonal = 0;
    for (uint32_t yj = 0; yj < r; ++yj)
      for (uint32_t yi = 0; yi < r; ++yi) {
        const size_t y = size_t(yj) * r + yi;
        for (size_t x = 0; x < texels; ++x) {
          if (x == y) continue;
          const float at_y = glm::dot(d[x], d[y]);
          float best8 = -2.0f, best4 = -2.0f;
          for (int dj = -1; dj <= 1; ++dj)
            for (int di = -1; di <= 1; ++di) {
              const int ni = int(yi) + di, nj = int(yj) + dj;
              if ((di == 0 && dj == 0) || ni < 0 || nj < 0 || ni >= int(r) || nj >= int(r)) continue;
              const float v = glm::dot(d[x], d[size_t(nj) * r + ni]);
              best8 = std::max(best8, v);
              if (di == 0 || dj == 0) best4 = std::max(best4, v);
            }
          fail8 += !(best8 > at_y);
          if (!(best4 > at_y)) {
            ++fail4;
            fail4_off_diagonal += yi != yj && yi != r - 1 - yj;
          }
        }
      }
    EXPECT_EQ(fail8, 0u) << "R = " << r;
    EXPECT_EQ(fail4_off_diagonal, 0u) << "R = " << r;
    if (r >= 3) {
      EXPECT_GT(fail4, 0u) << "R = " << r << ": 4-neighbours would do";
    }
  }
}

// Three occluded texels in a corner of the square, the rest visible: the corner texel (0,0) is
// nearer to the diagonal texel (1,1) than both of its 4-neighbours (1,0) and (0,1) are (one of
// the pairs that fail the 4-neighbour property above), and they are occluded too, so only the
// 8-neighbour (1,1) makes (0,0) a boundary texel: with 4-neighbour boundaries the SSDF at (1,1)
// would be too large.
TEST(SsdfFast, MatchesTheReferenceAtAnOccludedCorner) {
  for (uint32_t r : {5u, 16u, 32u}) {
    std::vector<uint8_t> mask(size_t(r) * r, 1);
    mask[0] = mask[1] = mask[r] = 0;
    const glm::vec3 corner = texel_direction(0, 0, r), diagonal = texel_direction(1, 1, r);
    ASSERT_GT(glm::dot(diagonal, corner), glm::dot(diagonal, texel_direction(1, 0, r))) << "R = " << r;
    const Agreement a = compare_with_reference(mask, r);
    EXPECT_LE(a.worst, kAgreement) << "R = " << r;
    EXPECT_EQ(a.sign_mismatches, 0u);
  }
}

TEST(SsdfFast, MatchesTheReferenceOnRandomBlobs) {
  double worst = 0.0;
  for (uint32_t r : {17u, 32u})
    for (uint32_t seed = 1; seed <= 6; ++seed) {
      const std::vector<uint8_t> mask = blob_mask(r, seed, 100 * r + seed);  // 1..6 caps
      const Agreement a = compare_with_reference(mask, r);
      EXPECT_LE(a.worst, kAgreement) << "R = " << r << ", seed " << seed;
      EXPECT_EQ(a.sign_mismatches, 0u);
      worst = std::max(worst, a.worst);
    }
  const std::vector<uint8_t> mask = blob_mask(64, 4, 7);
  const Agreement a = compare_with_reference(mask, 64);
  EXPECT_LE(a.worst, kAgreement) << "R = 64";
  EXPECT_EQ(a.sign_mismatches, 0u);
  std::printf("fast SSDF vs reference on random blobs: worst %.3g rad\n", std::max(worst, a.worst));
}

TEST(SsdfFast, MatchesTheReferenceOnAWallAndACheckerboard) {
  for (uint32_t r : {8u, 32u}) {
    std::vector<uint8_t> wall(size_t(r) * r), checker(size_t(r) * r);
    for (uint32_t j = 0; j < r; ++j)
      for (uint32_t i = 0; i < r; ++i) {
        // A tilted wall: the boundary is a great circle through the zenith at an angle.
        const glm::vec3 d = texel_direction(i, j, r);
        wall[size_t(j) * r + i] = 0.8f * d.x - 0.6f * d.y < 0.0f;
        // Every texel a boundary texel of its class: the largest boundary there is.
        checker[size_t(j) * r + i] = (i + j) % 2;
      }
    for (const auto* mask : {&wall, &checker}) {
      const Agreement a = compare_with_reference(*mask, r);
      EXPECT_LE(a.worst, kAgreement) << "R = " << r << (mask == &wall ? ", wall" : ", checkerboard");
      EXPECT_EQ(a.sign_mismatches, 0u);
    }
    // Checkerboard: every texel's nearest other-class texel is adjacent, within one spacing.
    for (float v : bake::ssdf_from_mask(checker, r)) EXPECT_LT(std::abs(v), std::sqrt(2.0f * float(std::numbers::pi)) / r);
  }
}

TEST(SsdfFast, MatchesTheReferenceOnBakedBunnyMaps) {
  const Scene scene = load_gltf(std::string(SGB_SCENES_DIR) + "/bunny_low.glb");
  const EmbreeScene embree(scene.positions, scene.triangles);
  bake::MapBakeSettings st;
  st.resolution = 128;
  const uint32_t count = 6, stride = uint32_t(scene.positions.size()) / count;
  std::vector<float> map(128 * 128);
  uint32_t two_class = 0;
  double worst = 0.0;
  for (uint32_t k = 0; k < count; ++k) {
    bake::bake_maps_embree(scene, embree, st, k * stride, 1, map);
    for (uint32_t rv : {32u, 64u}) {
      const std::vector<uint8_t> mask = bake::visibility_mask(map, 128, rv);
      const size_t visible = std::count(mask.begin(), mask.end(), 1);
      two_class += visible > 0 && visible < mask.size();
      const Agreement a = compare_with_reference(mask, rv);
      EXPECT_LE(a.worst, kAgreement) << "vertex " << k * stride << ", R_v = " << rv;
      EXPECT_EQ(a.sign_mismatches, 0u);
      worst = std::max(worst, a.worst);
    }
  }
  EXPECT_GE(two_class, count) << "most bunny vertices see both sky and bunny";
  std::printf("fast SSDF vs reference on %u bunny masks: worst %.3g rad\n", 2 * count, worst);
}

TEST(SsdfFast, BatchEqualsRowByRowOnAnyThreadCount) {
  const uint32_t r = 16, rv = 8, count = 5;
  std::vector<float> maps(count * r * r);
  std::mt19937 rng(3);
  for (uint32_t v = 0; v < count; ++v) {
    const std::vector<uint8_t> blobs = blob_mask(r, v + 1, 40 + v);
    for (size_t t = 0; t < blobs.size(); ++t) maps[v * r * r + t] = blobs[t] ? 0.0f : 0.25f + 0.5f * float(rng() % 2);
  }
  std::vector<float> one(count * rv * rv), two(one.size());
  const auto s1 = bake::ssdf_from_maps(maps, count, r, rv, one, 1);
  const auto s2 = bake::ssdf_from_maps(maps, count, r, rv, two, 2);
  EXPECT_EQ(one, two);
  EXPECT_EQ(s1.visible, s2.visible);
  EXPECT_EQ(s1.boundary, s2.boundary);
  uint64_t visible = 0;
  for (uint32_t v = 0; v < count; ++v) {
    const std::vector<uint8_t> mask = bake::visibility_mask(std::span<const float>(maps).subspan(v * r * r, r * r), r, rv);
    visible += std::count(mask.begin(), mask.end(), 1);
    const std::vector<float> row = bake::ssdf_from_mask(mask, rv);
    EXPECT_TRUE(std::equal(row.begin(), row.end(), one.begin() + v * rv * rv)) << "row " << v;
  }
  EXPECT_EQ(s1.visible, visible);
  EXPECT_GT(s1.boundary, 0u);
}

TEST(VisibilityMask, ACoarseTexelIsVisibleWhenHalfItsFineTexelsAre) {
  // R = 8, R_v = 2: each coarse texel is a 4 x 4 block; blocks with 8, 7, 16 and 0 visible texels.
  const uint32_t r = 8;
  std::vector<float> map(r * r, 0.3f);
  const auto fill = [&](uint32_t ci, uint32_t cj, uint32_t visible) {
    for (uint32_t k = 0; k < visible; ++k) map[(cj * 4 + k / 4) * r + ci * 4 + k % 4] = 0.0f;
  };
  fill(0, 0, 8);
  fill(1, 0, 7);
  fill(0, 1, 16);
  EXPECT_EQ(bake::visibility_mask(map, r, 2), (std::vector<uint8_t>{1, 0, 1, 0}));
  // R_v = R: the map's own classes; R_v = 1: the majority (24 of 64 visible: occluded).
  const std::vector<uint8_t> same = bake::visibility_mask(map, r, r);
  for (size_t t = 0; t < map.size(); ++t) EXPECT_EQ(same[t], map[t] == 0.0f ? 1 : 0);
  EXPECT_EQ(bake::visibility_mask(map, r, 1), std::vector<uint8_t>{0});
  // R_v = 4: 2 x 2 blocks; the 7-texel block fills fine row 0 and 3 texels of row 1, so its
  // upper right 2 x 2 has 3 visible.
  EXPECT_EQ(bake::visibility_mask(map, r, 4), (std::vector<uint8_t>{1, 1, 1, 1, 0, 0, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0}));
}

TEST(VisibilityMask, BadArgumentsSayWhatIsWrong) {
  const std::vector<float> map(128 * 128, 0.0f);
  const auto message = [](auto&& f) -> std::string {
    try {
      f();
    } catch (const InputError& e) {
      return std::string("input: ") + e.what();
    } catch (const Error& e) {
      return e.what();
    }
    return "no error";
  };
  const std::string not_divisor = message([&] { bake::visibility_mask(map, 128, 48); });
  EXPECT_NE(not_divisor.find("input: visibility resolution 48 does not divide the map resolution 128"), std::string::npos)
      << not_divisor;
  EXPECT_NE(not_divisor.find("1, 2, 4, 8, 16, 32, 64, 128"), std::string::npos) << not_divisor;
  const std::string zero = message([&] { bake::visibility_mask(map, 128, 0); });
  EXPECT_NE(zero.find("input: visibility resolution 0 is 0"), std::string::npos) << zero;
  const std::string size = message([&] { bake::visibility_mask(std::span<const float>(map).first(100), 128, 32); });
  EXPECT_NE(size.find("a 128x128 map needs 16384 values, got 100"), std::string::npos) << size;
  EXPECT_EQ(size.find("input: "), std::string::npos) << "a wrong size is a program error, not input";
  std::vector<float> out(32 * 32);
  const std::string mask_size = message([&] { bake::BoundarySsdf(32).compute(std::vector<uint8_t>(100), out); });
  EXPECT_NE(mask_size.find("a 32x32 mask needs 1024 values in and out, got 100 and 1024"), std::string::npos) << mask_size;
  const std::string batch = message([&] { bake::ssdf_from_maps(map, 2, 128, 32, out); });
  EXPECT_NE(batch.find("2 rows need 32768 map values (128x128 each) and 2048 outputs (32x32 each), got 16384 and 1024"),
            std::string::npos)
      << batch;
  EXPECT_NE(message([&] { bake::BoundarySsdf(0); }).find("input: ssdf: resolution 0"), std::string::npos);
  EXPECT_EQ(bake::default_visibility_resolution(128), 32u);
  EXPECT_EQ(bake::default_visibility_resolution(20), 20u);
}

TEST(SsdfAngle, MatchesTheDoublePrecisionChordAngle) {
  // Every float cosine near 1 (small angles, where the SSDF lives), then a sweep to -1.
  double worst = 0.0;
  const auto check = [&](float c) {
    const double chord = std::sqrt(std::max(0.0, 2.0 - 2.0 * double(c)));
    const double expected = 2.0 * std::asin(std::min(1.0, 0.5 * chord));
    worst = std::max(worst, std::abs(double(gpu::sgb_ssdf_angle(c)) - expected));
  };
  for (float c = 1.0f; c > 0.999f; c = std::nextafter(c, 0.0f)) check(c);
  for (int k = 0; k <= 2000000; ++k) check(1.0f - 2.0f * float(k) / 2000000.0f);
  check(-1.0000001f);
  check(1.0000001f);
  EXPECT_LE(worst, 4e-7);
  EXPECT_EQ(gpu::sgb_ssdf_angle(1.0f), 0.0f);
  EXPECT_NEAR(gpu::sgb_ssdf_angle(-1.0f), float(std::numbers::pi), 3e-7);
  std::printf("sgb_ssdf_angle vs double: worst %.3g rad\n", worst);
}
