#pragma once
// An Embree scene of the same triangles the device BVH holds: the independent reference for the
// compute traversal (tests, benchmarks) and, later, the reference path tracer. Embree 3.13.5;
// flush-to-zero and denormals-are-zero are set in every thread that traces (PLATFORM.md).
#include <cstdint>
#include <memory>
#include <span>

#include <glm/glm.hpp>

#include "shared/bvh.h"

namespace sgb {

class EmbreeScene {
 public:
  EmbreeScene(std::span<const glm::vec3> positions, std::span<const glm::uvec3> triangles);
  ~EmbreeScene();
  EmbreeScene(const EmbreeScene&) = delete;
  EmbreeScene& operator=(const EmbreeScene&) = delete;

  // Every query counts hits with t in the open interval (t_min, t_max), as the compute traversal
  // does (lib/bvh.glsl); Embree's own segment [tnear, tfar] includes its ends, so a ray that starts
  // exactly on a triangle would hit it at t = 0 (embree_segment).
  // rtcIntersect1: t = ray t_max and triangle = SGB_BVH_INVALID on a miss.
  gpu::RayHit intersect(const gpu::Ray& ray) const;
  // rtcOccluded1.
  bool occluded(const gpu::Ray& ray) const;
  // rtcIntersect8: up to 8 coherent rays at once (count <= 8; the rest of the packet is masked).
  void intersect8(const gpu::Ray* rays, gpu::RayHit* hits, uint32_t count) const;

  // Many rays on `threads` threads (0: hardware concurrency); returns the wall time in ms.
  double intersect(std::span<const gpu::Ray> rays, std::span<gpu::RayHit> hits, uint32_t threads = 0) const;
  double occluded(std::span<const gpu::Ray> rays, std::span<uint8_t> occluded, uint32_t threads = 0) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Sets flush-to-zero and denormals-are-zero for the calling thread (Embree's recommendation).
void set_embree_thread_flags();

}  // namespace sgb
