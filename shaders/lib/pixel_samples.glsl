#ifndef SGB_LIB_PIXEL_SAMPLES_GLSL
#define SGB_LIB_PIXEL_SAMPLES_GLSL
// The scrambled 2-D Sobol (0,2)-sequence of engine/core/pixel_samples.h, bit for bit: point
// `index` in [0, 1)^2 (24 bits each).

uint sgb_sobol_dimension1(uint index) {
  uint r = 0u;
  for (uint v = 1u << 31; index != 0u; index >>= 1, v ^= v >> 1)
    if ((index & 1u) != 0u) r ^= v;
  return r;
}

vec2 sgb_pixel_sample(uint index, uvec2 scramble) {
  uint x = bitfieldReverse(index) ^ scramble.x, y = sgb_sobol_dimension1(index) ^ scramble.y;
  return vec2(float(x >> 8), float(y >> 8)) * (1.0 / 16777216.0);
}

// core/pixel_samples.h centred_coordinate and centred_pixel_sample.
uint sgb_centred_coordinate(uint x24, uint samples) {
  uint stride = 0x1000000u / max(samples, 1u);
  return x24 / stride * stride + (x24 % stride + stride / 2u) % stride;
}
vec2 sgb_centred_pixel_sample(uint index, uint samples) {
  uint x = sgb_centred_coordinate(bitfieldReverse(index) >> 8, samples);
  uint y = sgb_centred_coordinate(sgb_sobol_dimension1(index) >> 8, samples);
  return vec2(float(x), float(y)) * (1.0 / 16777216.0);
}

#endif
