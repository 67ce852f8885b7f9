#ifndef SGB_SHARED_BAKE_VISIBILITY_H
#define SGB_SHARED_BAKE_VISIBILITY_H
// Layout of the "bake-visibility" kernel (shaders/bake_visibility.comp) and the SSDF's angle
// function, shared with the host SSDF (bake/visibility.h) so both compute the same numbers.
//
// Input: rows of R x R encoded distance maps (float, 0 = miss = visible). Output: per row the
// R_v x R_v SSDF of the map's visibility mask at R_v (R_v divides R; a coarse texel is visible
// when at least half of the fine texels it covers are), in radians. One work group per row:
//   1. the mask (bits in shared memory) and the texels sorted by class (visible from the front,
//      occluded from the back of one shared list); invocation lid queries the texels of slots
//      lid + k * GROUP (k < SGB_BAKE_VISIBILITY_QUERIES, directions in registers), so its
//      visible queries are the first k and its occluded ones the rest;
//   2. the boundary texels (an 8-neighbour of the other class; 4-neighbours are not enough
//      along the square's diagonals, bake/visibility.h) in chunks of SGB_BAKE_VISIBILITY_CHUNK
//      directions in shared memory; each entry, loaded once, against all of the invocation's
//      queries of the other class, each keeping its largest dot product;
//   3. the angle: sgb_ssdf_angle below, minus half a texel spacing, signed by the class.
// Shared memory: R_v^2 uints (the sorted texels) + 3 floats per chunk entry + the mask's bits:
// 22.5 KiB at the largest R_v, SGB_BAKE_VISIBILITY_MAX_RESOLUTION (lavapipe has 32 KiB).
#include "shared/hemisphere.h"

#define SGB_BAKE_VISIBILITY_GROUP 256
#define SGB_BAKE_VISIBILITY_MAX_RESOLUTION 64
#define SGB_BAKE_VISIBILITY_MAX_TEXELS (SGB_BAKE_VISIBILITY_MAX_RESOLUTION * SGB_BAKE_VISIBILITY_MAX_RESOLUTION)
// Texels one invocation queries at most: MAX_TEXELS / GROUP.
#ifndef SGB_BAKE_VISIBILITY_QUERIES
#define SGB_BAKE_VISIBILITY_QUERIES 16
#endif
// bake_visibility_small.comp: R_v <= 32 fits 4 texels per invocation.
#define SGB_BAKE_VISIBILITY_SMALL_QUERIES 4
#define SGB_BAKE_VISIBILITY_CHUNK 512
#define SGB_BAKE_VISIBILITY_BINDING_MAPS 0  // storage buffer of float, read: rows of R * R
#define SGB_BAKE_VISIBILITY_BINDING_SSDF 1  // storage buffer of float, written: rows of R_v * R_v

SGB_GPU_BEGIN
struct BakeVisibilityParams {
  uint vertex_count;           // rows in this dispatch
  uint map_resolution;         // R
  uint resolution;             // R_v, divides R, at most SGB_BAKE_VISIBILITY_MAX_RESOLUTION
  uint pad0;
  float half_texel_spacing;    // 0.5 sqrt(2 pi / R_v^2), computed once on the host (the same float)
  uint pad1, pad2, pad3;
};

// The angle between two unit vectors from their dot product c, the brute-force reference's
// 2 asin(chord / 2) with chord = sqrt(2 - 2c), without built-in asin or atan (Vulkan lets them
// err by thousands of ULPs; lavapipe's atan was measured 0.5-6% off): with h = sin(theta/2) =
// sqrt((1 - c) / 2) (bit for bit the reference's chord / 2: scaling by 2 and 4 is exact) and
// k = cos(theta/2) = sqrt((1 + c) / 2), theta / 2 = atan(h / k) for h <= k, else
// pi/2 - atan(k / h), both on [0, 1] where sgb_atan_unit (shared/hemisphere.h) is good to 5e-8.
// k comes from c, not from sqrt(1 - h^2): near theta = pi that would cancel (5.8e-5 rad off).
// Within 4e-7 rad (2 ULPs at theta ~ 2) of the double-precision angle of the same c.
SGB_INLINE float sgb_ssdf_angle(float c) {
  float h = sqrt(clamp(0.5f * (1.0f - c), 0.0f, 1.0f));
  float k = sqrt(clamp(0.5f * (1.0f + c), 0.0f, 1.0f));
  float half_angle = h <= k ? sgb_atan_unit(h / k) : 1.57079633f - sgb_atan_unit(k / h);
  return 2.0f * half_angle;
}
SGB_GPU_END
SGB_CHECK_SIZE(sgb::gpu::BakeVisibilityParams, 32)

#endif
