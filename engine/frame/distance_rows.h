#pragma once
// The indirect gather's distance-map rows (layout: shared/indirect.h, SGB_INDIRECT_BINDING_ROWS):
// per texel, its PCA basis values as signed bytes with one scale, then the texel's mean. One row
// is one sample's whole read; 64 bytes at N_D 48 (the float16 basis and a separate mean took 100).
#include <cstdint>
#include <span>
#include <vector>

namespace sgb {

// Words of one row for `padded` basis values (a multiple of 8): padded / 4 words of bytes, the
// mean, the scale, zero words up to a multiple of 4 (the shader reads it as uvec4s).
uint32_t distance_row_words(uint32_t padded);

// basis: texels x padded values, a texel's values together (texel-major); mean: one per texel.
// Each value is rounded to a signed byte of its texel's largest magnitude / 127, so its error is
// at most half that step; a texel whose values are all zero gets scale 0.
std::vector<uint32_t> pack_distance_rows(std::span<const float> basis, std::span<const float> mean, uint32_t padded);

// What the shader reads back from a row: basis value j, the mean, the scale.
float distance_row_value(std::span<const uint32_t> row, uint32_t padded, uint32_t j);
float distance_row_mean(std::span<const uint32_t> row, uint32_t padded);
float distance_row_scale(std::span<const uint32_t> row, uint32_t padded);

}  // namespace sgb
