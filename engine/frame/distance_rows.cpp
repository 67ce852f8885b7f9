#include "frame/distance_rows.h"

#include <algorithm>
#include <bit>
#include <cmath>

#include "core/error.h"

namespace sgb {

uint32_t distance_row_words(uint32_t padded) { return (padded / 4 + 2 + 3) / 4 * 4; }

std::vector<uint32_t> pack_distance_rows(std::span<const float> basis, std::span<const float> mean, uint32_t padded) {
  if (padded == 0 || padded % 8 != 0 || basis.size() != mean.size() * padded)
    throw Error("pack_distance_rows: expected a positive multiple of 8 values per texel and one mean per texel");
  const size_t texels = mean.size(), words = padded / 4, row_words = distance_row_words(padded);
  std::vector<uint32_t> rows(texels * row_words, 0u);
  for (size_t t = 0; t < texels; ++t) {
    const float* b = basis.data() + t * padded;
    float largest = 0.0f;
    for (uint32_t j = 0; j < padded; ++j) largest = std::max(largest, std::abs(b[j]));
    const float scale = largest / 127.0f, inv = largest > 0.0f ? 127.0f / largest : 0.0f;
    uint32_t* row = rows.data() + t * row_words;
    for (uint32_t j = 0; j < padded; ++j) {
      const int q = std::clamp(int(std::lround(b[j] * inv)), -127, 127);
      row[j / 4] |= uint32_t(uint8_t(int8_t(q))) << (8 * (j % 4));
    }
    row[words] = std::bit_cast<uint32_t>(mean[t]);
    row[words + 1] = std::bit_cast<uint32_t>(scale);
  }
  return rows;
}

float distance_row_value(std::span<const uint32_t> row, uint32_t padded, uint32_t j) {
  // As the shader's unpack_bytes: the byte shifted to the top, then arithmetically back.
  const int32_t byte = int32_t(row[j / 4] << (24 - 8 * (j % 4))) >> 24;
  return float(byte) * distance_row_scale(row, padded);
}

float distance_row_mean(std::span<const uint32_t> row, uint32_t padded) { return std::bit_cast<float>(row[padded / 4]); }

float distance_row_scale(std::span<const uint32_t> row, uint32_t padded) { return std::bit_cast<float>(row[padded / 4 + 1]); }

}  // namespace sgb
