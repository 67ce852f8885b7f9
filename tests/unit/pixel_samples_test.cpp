// The sub-pixel sample patterns (engine/core/pixel_samples.h): the (0,2)-sequence's prefixes and
// blocks are (0, m, 2)-nets (one point in every elementary interval), scrambled or centred, and the
// renderer's centred blocks are centred on the pixel.
#include <gtest/gtest.h>

#include <set>

#include "core/pixel_samples.h"

namespace sgb {
namespace {

// Points [first, first + 2^m): every interval [i / 2^a, (i + 1) / 2^a) x [j / 2^(m-a), ...) holds one.
template <class Point>
void expect_net(uint32_t first, uint32_t m, Point&& point) {
  const uint32_t n = 1u << m;
  for (uint32_t a = 0; a <= m; ++a) {
    std::set<std::pair<uint32_t, uint32_t>> cells;
    for (uint32_t i = first; i < first + n; ++i) {
      const glm::dvec2 p = point(i);
      ASSERT_GE(p.x, 0.0);
      ASSERT_LT(p.x, 1.0);
      ASSERT_GE(p.y, 0.0);
      ASSERT_LT(p.y, 1.0);
      cells.insert({uint32_t(p.x * double(1u << a)), uint32_t(p.y * double(1u << (m - a)))});
    }
    EXPECT_EQ(cells.size(), n) << "points " << first << " + " << n << ", intervals 2^" << a << " x 2^" << (m - a);
  }
}

TEST(PixelSamples, ScrambledPrefixesAreNets) {
  for (uint64_t stream : {0ull, 1ull, 12345ull}) {
    const glm::uvec2 scramble = pixel_sample_scramble(7, stream);
    for (uint32_t m = 0; m <= 8; ++m) expect_net(0, m, [&](uint32_t i) { return pixel_sample(i, scramble); });
  }
}

TEST(PixelSamples, CentredBlocksAreNetsCentredOnThePixel) {
  for (uint32_t m = 0; m <= 6; ++m) {
    const uint32_t S = 1u << m;
    for (uint32_t frame : {0u, 1u, 5u}) {
      expect_net(frame * S, m, [&](uint32_t i) { return glm::dvec2(centred_pixel_sample(i, S)); });
    }
    glm::dvec2 mean(0.0);
    for (uint32_t i = 0; i < S; ++i) mean += glm::dvec2(centred_pixel_sample(i, S));
    mean /= double(S);
    EXPECT_DOUBLE_EQ(mean.x, 0.5) << "S " << S;
    EXPECT_DOUBLE_EQ(mean.y, 0.5) << "S " << S;
  }
  // S 4: the rooks pattern (1/8, 1/8), (5/8, 5/8), (3/8, 7/8), (7/8, 3/8).
  EXPECT_EQ(centred_pixel_sample(1, 4), glm::vec2(0.625f, 0.625f));
  EXPECT_EQ(centred_pixel_sample(2, 4), glm::vec2(0.375f, 0.875f));
}

}  // namespace
}  // namespace sgb
