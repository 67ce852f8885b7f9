// The indirect gather's distance-map rows (frame/distance_rows.h): layout, rounding bound, and
// the degenerate rows.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "core/error.h"
#include "frame/distance_rows.h"

namespace sgb {
namespace {

TEST(DistanceRows, WordsPerRowAreTheBytesThenMeanAndScalePaddedToUvec4s) {
  EXPECT_EQ(distance_row_words(8), 4u);    // 2 words of bytes + mean + scale
  EXPECT_EQ(distance_row_words(16), 8u);   // 4 + 2, padded
  EXPECT_EQ(distance_row_words(48), 16u);  // 12 + 2, padded: one 64-byte line
  EXPECT_EQ(distance_row_words(64), 20u);  // 16 + 2, padded
}

TEST(DistanceRows, ValuesRoundTripWithinHalfAStepOfTheirRowsScale) {
  const uint32_t padded = 48, texels = 200;
  std::mt19937 rng(7);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  std::vector<float> basis(texels * padded), mean(texels);
  for (uint32_t t = 0; t < texels; ++t) {
    // Rows of very different magnitudes, as an eigenvector's values are from texel to texel.
    const float magnitude = std::pow(10.0f, float(int(t % 7)) - 5.0f);
    for (uint32_t j = 0; j < padded; ++j) basis[t * padded + j] = magnitude * normal(rng);
    mean[t] = 0.01f * float(t) - 0.5f;
  }
  const std::vector<uint32_t> rows = pack_distance_rows(basis, mean, padded);
  const uint32_t words = distance_row_words(padded);
  ASSERT_EQ(rows.size(), size_t(texels) * words);
  for (uint32_t t = 0; t < texels; ++t) {
    const std::span<const uint32_t> row(rows.data() + size_t(t) * words, words);
    float largest = 0.0f;
    for (uint32_t j = 0; j < padded; ++j) largest = std::max(largest, std::abs(basis[t * padded + j]));
    const float scale = distance_row_scale(row, padded);
    EXPECT_FLOAT_EQ(scale, largest / 127.0f) << "texel " << t;
    EXPECT_EQ(distance_row_mean(row, padded), mean[t]) << "texel " << t;
    for (uint32_t j = 0; j < padded; ++j) {
      const float v = basis[t * padded + j], back = distance_row_value(row, padded, j);
      EXPECT_LE(std::abs(back - v), 0.5f * scale * (1.0f + 1e-5f)) << "texel " << t << " value " << j;
      // The largest one is exact up to float rounding (it is +-127 steps).
      if (std::abs(v) == largest) {
        EXPECT_NEAR(back, v, 1e-6f * largest);
      }
    }
    EXPECT_EQ(row[words - 2], 0u);  // the padding words
    EXPECT_EQ(row[words - 1], 0u);
  }
}

TEST(DistanceRows, AZeroRowHasScaleZeroAndNoNan) {
  const std::vector<float> basis(8, 0.0f), mean{0.25f};
  const std::vector<uint32_t> rows = pack_distance_rows(basis, mean, 8);
  EXPECT_EQ(distance_row_scale(rows, 8), 0.0f);
  EXPECT_EQ(distance_row_mean(rows, 8), 0.25f);
  for (uint32_t j = 0; j < 8; ++j) EXPECT_EQ(distance_row_value(rows, 8, j), 0.0f);
}

TEST(DistanceRows, NegativeExtremeAndSignsAreKept) {
  std::vector<float> basis{-2.0f, 1.0f, -1.0f, 0.0f, 2.0f, -0.5f, 0.5f, 1e-4f};
  const std::vector<uint32_t> rows = pack_distance_rows(basis, std::vector<float>{0.0f}, 8);
  const float step = 2.0f / 127.0f;
  for (uint32_t j = 0; j < 8; ++j) EXPECT_NEAR(distance_row_value(rows, 8, j), basis[j], 0.5f * step) << j;
  EXPECT_FLOAT_EQ(distance_row_value(rows, 8, 0), -2.0f);
  EXPECT_FLOAT_EQ(distance_row_value(rows, 8, 4), 2.0f);
}

TEST(DistanceRows, MismatchedSizesAreRejected) {
  EXPECT_THROW(pack_distance_rows(std::vector<float>(7), std::vector<float>(1), 8), Error);   // not a row
  EXPECT_THROW(pack_distance_rows(std::vector<float>(12), std::vector<float>(1), 12), Error);  // not a multiple of 8
  EXPECT_THROW(pack_distance_rows(std::vector<float>(16), std::vector<float>(1), 8), Error);  // two rows, one mean
}

}  // namespace
}  // namespace sgb
