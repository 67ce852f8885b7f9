#pragma once
// Sub-pixel sample positions: the 2-D Sobol (0,2)-sequence (van der Corput in x, Sobol's second
// dimension in y), scrambled by XOR of random digits. Every prefix of 2^m points has exactly one
// point in each of the 2^m elementary intervals of every shape (1 x 2^m, 2 x 2^(m-1), ...), and
// random-digit scrambling keeps that (Kollig & Keller 2002) while making each point uniform on the
// square: a progressive, stratified box filter whose first N samples are the N-sample pattern.
// The reference tracer scrambles each pixel's sequence by its own random digits: its samples are
// uniform over the pixel, so its images are unbiased box-filtered estimates. The renderer's
// antialiasing (every pixel's sub-sample k at the same offset) uses centred_pixel_sample instead:
// one scramble for the whole image would move every pixel's few samples the same way, a sub-pixel
// shift of the image (measured: relMSE 0.0065 instead of 0.0037 with 4 samples, 0.027 with 2).
#include <cstdint>

#include <glm/glm.hpp>

#include "core/hash.h"

namespace sgb {

constexpr uint32_t reverse_bits32(uint32_t v) {
  v = ((v >> 1) & 0x55555555u) | ((v & 0x55555555u) << 1);
  v = ((v >> 2) & 0x33333333u) | ((v & 0x33333333u) << 2);
  v = ((v >> 4) & 0x0F0F0F0Fu) | ((v & 0x0F0F0F0Fu) << 4);
  v = ((v >> 8) & 0x00FF00FFu) | ((v & 0x00FF00FFu) << 8);
  return (v >> 16) | (v << 16);
}

// Sobol's second dimension (primitive polynomial x + 1): direction numbers v_0 = 2^31,
// v_j = v_(j-1) ^ (v_(j-1) >> 1).
constexpr uint32_t sobol_dimension1(uint32_t index) {
  uint32_t r = 0;
  for (uint32_t v = 1u << 31; index != 0; index >>= 1, v ^= v >> 1)
    if (index & 1u) r ^= v;
  return r;
}

// Two 32-bit digit scrambles from a seed and a stream (a pixel, or a frame's pattern).
inline glm::uvec2 pixel_sample_scramble(uint64_t seed, uint64_t stream) {
  const uint64_t h = mix64(seed ^ mix64(stream ^ 0xA24BAED4963EE407ull));
  return glm::uvec2(uint32_t(h), uint32_t(h >> 32));
}

// Point `index` of the scrambled sequence, in [0, 1)^2 (24 bits each, exact in float).
inline glm::dvec2 pixel_sample(uint32_t index, glm::uvec2 scramble) {
  const uint32_t x = reverse_bits32(index) ^ scramble.x, y = sobol_dimension1(index) ^ scramble.y;
  return glm::dvec2(double(x >> 8), double(y >> 8)) * (1.0 / 16777216.0);
}

// The unscrambled sequence's point `index` moved by half a stratum of a block of S points, within
// its stratum (1 / S wide in each coordinate; modulo its width): the S points of every block of S
// (S a power of two) stay a (0, m, 2)-net, frame 0's block is the strata centres, whose mean is the
// pixel's centre, and over blocks the points fill the square as the sequence does.
inline uint32_t centred_coordinate(uint32_t x24, uint32_t samples) {
  const uint32_t stride = 0x1000000u / (samples ? samples : 1u);
  return x24 / stride * stride + (x24 % stride + stride / 2) % stride;
}
inline glm::vec2 centred_pixel_sample(uint32_t index, uint32_t samples) {
  const uint32_t x = centred_coordinate(reverse_bits32(index) >> 8, samples);
  const uint32_t y = centred_coordinate(sobol_dimension1(index) >> 8, samples);
  return glm::vec2(float(x), float(y)) * (1.0f / 16777216.0f);
}

}  // namespace sgb
