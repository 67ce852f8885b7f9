#pragma once
// Ray sets for validating the compute traversal against Embree and for the ray benchmark: coherent
// camera rays in tile order, incoherent rays, and adversarial ones (axis-aligned, grazing, starting
// on a surface, aimed exactly at vertices and edges). Deterministic for a given seed.
#include <cstdint>
#include <span>
#include <vector>

#include <glm/glm.hpp>

#include "scene/camera.h"
#include "shared/bvh.h"

namespace sgb::raysets {

// One ray per pixel through pixel centres, ordered tile by tile (tile x tile pixels, tile a power
// of two, Morton order inside the tile) so that one compute work group traces one tile. t in [0, inf).
std::vector<gpu::Ray> camera_rays(const Camera& camera, uint32_t width, uint32_t height, uint32_t tile = 8);

// Origins uniform in the box grown by `margin` of its size, directions uniform on the sphere.
std::vector<gpu::Ray> random_rays(glm::vec3 lo, glm::vec3 hi, size_t count, uint64_t seed, float margin = 0.25f);

// Like random_rays, with directions exactly +-X, +-Y or +-Z (zero components).
std::vector<gpu::Ray> axis_aligned_rays(glm::vec3 lo, glm::vec3 hi, size_t count, uint64_t seed);

// Rays from a point on a random triangle, offset off it, that leave at a grazing angle
// (within about 0.5 degrees of its plane) towards the front side.
std::vector<gpu::Ray> grazing_rays(std::span<const glm::vec3> positions, std::span<const glm::uvec3> triangles, size_t count,
                                   uint64_t seed);

// Rays that start on a random triangle (offset by offset_ray_origin) into its front hemisphere,
// cosine-distributed: the bake's and the indirect gather's rays.
std::vector<gpu::Ray> surface_hemisphere_rays(std::span<const glm::vec3> positions, std::span<const glm::uvec3> triangles,
                                              size_t count, uint64_t seed);

// For each incoming ray that hit (hits from either tracer), one cosine-distributed ray leaving the
// hit point on the side the incoming ray came from: the indirect gather's incoherent rays.
std::vector<gpu::Ray> hemisphere_rays_from_hits(std::span<const gpu::Ray> incoming, std::span<const gpu::RayHit> hits,
                                                std::span<const glm::vec3> positions, std::span<const glm::uvec3> triangles,
                                                uint64_t seed);

// Rays from random origins aimed exactly at a vertex or a point on an edge of a random triangle:
// the watertightness check.
std::vector<gpu::Ray> edge_vertex_rays(std::span<const glm::vec3> positions, std::span<const glm::uvec3> triangles,
                                       glm::vec3 lo, glm::vec3 hi, size_t count, uint64_t seed);

// The host twin of sgb_offset_ray_origin (shaders/lib/bvh.glsl): moves p off its surface along
// the geometric normal ng by a few ULPs (Waechter and Binder, Ray Tracing Gems, chapter 6).
glm::vec3 offset_ray_origin(glm::vec3 p, glm::vec3 ng);

}  // namespace sgb::raysets

namespace sgb::raysets {

// A procedural scene for tests that must not depend on a file: a UV sphere (radius 0.5 at
// (0, 0.5, 0), `segments` x segments/2 quads), a floor grid on y = 0 and a cube standing on it.
struct TriangleSoup {
  std::vector<glm::vec3> positions;
  std::vector<glm::uvec3> triangles;
};
TriangleSoup procedural_scene(uint32_t segments = 64);

}  // namespace sgb::raysets
