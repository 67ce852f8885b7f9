#pragma once
// Visibility for SG direct light (issue 5, item 3; METHOD.md section 3.5): a vertex's spherical
// signed distance function (SSDF) from its baked distance map. Visible means the ray escaped (the
// map holds 0). SSDF(w) is the angle from w to the nearest visibility boundary, positive where w
// is visible, negative where it is occluded: the quantity the SG direct pass turns into a soft
// shadow (the visible part of a lobe around w is the lobe's hemispherical integral with
// cos = sin(SSDF)). It interpolates between vertices without ghosting (an angle, not a binary
// mask) and can be compressed like the distances. The horizon is not a boundary: the direct
// pass's cosine term handles it.
//
// Three levels:
//   - ssdf_from_map: the brute-force reference (every texel against every texel of the other
//     class, O(texels^2) per vertex, 95 ms at 128 x 128 in bench_visibility): the check, not the
//     production path;
//   - visibility_mask + BoundarySsdf (ssdf_from_maps for a batch): the production host path, at
//     the visibility resolution R_v, exact (equal to ssdf_from_map of the mask to float
//     rounding) because it compares each texel only with the other class's boundary texels;
//   - bake/device_visibility.h: the same on the device (pass "bake-visibility").
//
// Why the boundary is enough, and why it takes 8-neighbours: for every pair of texels x != y of
// an R x R map, some 8-neighbour n of y has dot(x, n) > dot(x, y) (checked exhaustively, in float,
// with no ties, for R = 1-5, 7, 8, 16, 17, 32, 63, 64 and 128; tests/bake/visibility_test.cpp keeps
// the check for several sizes). So the texel of class B nearest to x cannot have only B
// neighbours: it is a boundary texel of B. With 4-neighbours the property fails, and only for y
// on the square's diagonals, where the concentric mapping folds: there the diagonal neighbour
// toward x is nearer than both 4-neighbours (8,064 of the 2.7e8 pairs at R = 128).
#include <cstdint>
#include <span>
#include <vector>

namespace sgb::bake {

// `map`: one vertex's R x R encoded distances (0 = miss = visible). Returns R x R angles in
// radians, |SSDF| <= pi. The boundary lies between the nearest texels of opposite class, so the
// distance is the angle to the nearest texel of the other class minus half the texel spacing
// sqrt(2 pi / R^2); a map with one class only gets +pi (all visible) or -pi (all occluded). The
// largest dot product is a float; its angle is taken in double (a float asin of the rounded chord
// would be off by up to 6e-5 rad near pi).
std::vector<float> ssdf_from_map(std::span<const float> map, uint32_t resolution);

// The visibility resolution the bake uses unless told otherwise: min(32, R).
uint32_t default_visibility_resolution(uint32_t map_resolution);

// Throws sgb::InputError unless 1 <= R_v, R_v divides R (a visibility texel is a block of map
// texels). The message names both and the divisors to choose from.
void check_visibility_resolution(uint32_t map_resolution, uint32_t visibility_resolution);

// The visibility mask of one R x R map at R_v: R_v x R_v bytes, 1 = visible. The concentric
// mapping maps the unit square, so a coarse texel is exactly the union of the (R/R_v)^2 fine
// texels it covers (all of equal solid angle); it is visible when at least half of them are.
// Throws sgb::InputError for a bad R_v (check_visibility_resolution), sgb::Error for a map of the
// wrong size.
std::vector<uint8_t> visibility_mask(std::span<const float> map, uint32_t map_resolution,
                                     uint32_t visibility_resolution);

// The exact SSDF of R x R masks by boundary texels: the texel directions (structure of arrays)
// are built once per resolution; each call sorts the texels by class, lists each class's
// boundary texels (an 8-neighbour of the other class inside the square) and takes, for every
// texel, the largest dot product with the other class's boundary, 16 texels per sweep in 4-wide
// (SSE2) or 8-wide (AVX2, where the CPU has it) vectors. The angle is gpu::sgb_ssdf_angle (shared/bake_visibility.h, the device's), then
// as ssdf_from_map. Cost ~ texels x boundary length instead of texels^2 / 2.
class BoundarySsdf {
 public:
  explicit BoundarySsdf(uint32_t resolution);
  uint32_t resolution() const { return r_; }

  struct Stats {
    uint64_t visible = 0;   // visible texels
    uint64_t boundary = 0;  // boundary texels of both classes
  };
  // `mask`: R x R bytes, nonzero = visible; `out`: R x R angles. Thread-safe (const, no shared
  // scratch). Throws sgb::Error for spans of the wrong size.
  Stats compute(std::span<const uint8_t> mask, std::span<float> out) const;

 private:
  uint32_t r_;
  float half_spacing_;
  std::vector<float> x_, y_, z_;
};

// Convenience: BoundarySsdf(resolution).compute on one mask.
std::vector<float> ssdf_from_mask(std::span<const uint8_t> mask, uint32_t resolution);

// A batch: `maps` holds `count` rows of R x R encoded distances; `out` gets `count` rows of
// R_v x R_v SSDF values (visibility_mask, then BoundarySsdf), on `threads` threads (0: all
// cores). Returns the totals of the rows' Stats. Throws as visibility_mask, and sgb::Error for
// spans of the wrong size.
BoundarySsdf::Stats ssdf_from_maps(std::span<const float> maps, uint32_t count, uint32_t map_resolution,
                                   uint32_t visibility_resolution, std::span<float> out, uint32_t threads = 0);

}  // namespace sgb::bake
