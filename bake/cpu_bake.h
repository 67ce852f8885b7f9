#pragma once
// The CPU bake of the per-vertex distance maps with Embree (issue 5, item 7): the check for the
// compute bake and the benchmark's baseline. For every vertex, one ray per texel of its R x R
// equal-area hemisphere map (shaders/shared/hemisphere.h), from the vertex moved off its surface
// (bake_origins), in the vertex's own frame; each texel stores the encoded distance to the
// nearest surface (0 for a miss).
#include <cstdint>
#include <span>
#include <vector>

#include "scene/embree_scene.h"
#include "scene/scene.h"

namespace sgb::bake {

struct MapBakeSettings {
  uint32_t resolution = 128;    // R: maps are R x R
  float distance_scale = 0.0f;  // s of the encoding s / (s + d); 0: default_distance_scale(scene)
  float normal_offset = 0.0f;   // ray origins move this far along the normal; 0: default_normal_offset(scene)
  uint32_t threads = 0;         // 0: all cores
  bool embree_packets = true;   // CPU bake: rtcIntersect8 on 8 neighbouring texels (else rtcIntersect1)
};

// A tenth of the scene's bounding-box diagonal: 0.5 of the encoded range at a tenth of the scene.
float default_distance_scale(const Scene& scene);
// 1e-5 of the diagonal: far below any feature, far above float rounding at the vertex.
float default_normal_offset(const Scene& scene);

// Every vertex's ray origin: the vertex moved `normal_offset` along its normal and up to the same
// distance along its tangent plane toward the mean centroid of the triangles that use it (at most
// a quarter of the way). The tangential step matters where a vertex lies on another surface: a
// vertex on the bottom edge of a box standing on a floor has a sideways normal, so the normal
// offset alone leaves the origin on the floor's plane, and rays leaving it upward "hit" the floor
// at t = 0 (Embree, t >= tnear) or rays going down miss it (t > 0 in the compute traversal) and
// see the sky through the floor; moved into its own face, the origin is above the floor and both
// bakes find the floor below and nothing above (NOTES.md, issue 5).
std::vector<glm::vec3> bake_origins(const Scene& scene, float normal_offset);

// Maps of vertices [first, first + count) into `out` (count rows of R * R floats, row-major
// texels: row j, column i at j * R + i). Throws sgb::Error for a range outside the scene or an
// output of the wrong size. Returns the number of rays traced.
uint64_t bake_maps_embree(const Scene& scene, const EmbreeScene& embree, const MapBakeSettings& settings,
                          uint32_t first, uint32_t count, std::span<float> out);
// The same from origins computed once by the caller (bake_origins for the settings' offset, every
// vertex): a bake in many batches then does not recompute them per batch.
uint64_t bake_maps_embree(const Scene& scene, const EmbreeScene& embree, const MapBakeSettings& settings,
                          std::span<const glm::vec3> origins, uint32_t first, uint32_t count, std::span<float> out);

}  // namespace sgb::bake
