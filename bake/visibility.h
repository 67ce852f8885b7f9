#pragma once
// Visibility for SG direct light (issue 5, item 3; METHOD.md section 3.5), host reference: a
// vertex's spherical signed distance function (SSDF) from its baked distance map. Visible means
// the ray escaped (the map holds 0). SSDF(w) is the angle from w to the nearest visibility
// boundary, positive where w is visible, negative where it is occluded: the quantity the SG
// direct pass turns into a soft shadow (the visible part of a lobe around w is the lobe's
// hemispherical integral with cos = sin(SSDF)). It interpolates between vertices without
// ghosting (an angle, not a binary mask) and can be compressed like the distances.
//
// This is the brute-force reference (every texel against every texel of the other class,
// O(texels^2) per vertex): the check for a faster device version, not the production path.
#include <cstdint>
#include <span>
#include <vector>

namespace sgb::bake {

// `map`: one vertex's R x R encoded distances (0 = miss = visible). Returns R x R angles in
// radians, |SSDF| <= pi. The boundary lies between the nearest texels of opposite class, so the
// distance is the angle to the nearest texel of the other class minus half the texel spacing
// sqrt(2 pi / R^2); a map with one class only gets +pi (all visible) or -pi (all occluded).
std::vector<float> ssdf_from_map(std::span<const float> map, uint32_t resolution);

}  // namespace sgb::bake
