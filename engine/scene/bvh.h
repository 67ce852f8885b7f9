#pragma once
// The device BVH (layout: shaders/shared/bvh.h), built on the host with Embree's BVH builder
// (rtcBuildBVH): binary SAH, high quality (spatial splits) by default, leaves of up to 4 triangles.
#include <cstdint>
#include <span>
#include <vector>

#include <glm/glm.hpp>

#include "shared/bvh.h"

namespace sgb {

enum class BvhQuality { Low, Medium, High };  // Embree's RTC_BUILD_QUALITY_*; High adds spatial splits

struct BvhBuildOptions {
  BvhQuality quality = BvhQuality::High;
  uint32_t max_leaf_size = 4;     // at most SGB_BVH_MAX_LEAF
  float traversal_cost = 1.0f;    // SAH cost of one node step (two box tests) ...
  float intersection_cost = 1.0f;  // ... against one triangle test
  float split_capacity = 1.5f;    // spatial splits may grow the references up to this factor
};

struct BvhStats {
  uint32_t node_count = 0;
  uint32_t leaf_count = 0;
  uint32_t triangle_references = 0;  // > triangles when spatial splits duplicated some
  uint32_t max_depth = 0;            // root = depth 1
  double sah_cost = 0.0;             // expected cost of a random ray through the root's box
  double build_ms = 0.0;
};

struct Bvh {
  gpu::BvhHeader header;                    // the quantization grid of the child boxes
  std::vector<gpu::BvhNode> nodes;          // nodes[0] is the root
  std::vector<gpu::BvhTriangle> triangles;  // leaf order
  glm::vec3 bounds_min{0.0f}, bounds_max{0.0f};
  BvhStats stats;
};

// The node texel buffer's contents: the header, then the nodes (shared/bvh.h).
std::vector<uint32_t> bvh_node_texels(const Bvh& bvh);

// The triangles (leaf order) three times each, for shaders that define SGB_BVH_ROTATED_TRIANGLES
// (lib/bvh.glsl): entry 3 i + k is triangle i with its vertices' components rotated to the order
// (k + 1, k + 2, k) mod 3; the id stays in v0.w.
std::vector<gpu::BvhTriangle> bvh_rotated_triangles(const Bvh& bvh);

// Decodes a child's box on the host exactly as the shaders do (tests).
void bvh_child_bounds(const gpu::BvhHeader& header, const gpu::BvhChild& child, glm::vec3& lo, glm::vec3& hi);

// The texels of an origin-path buffer (layout: shared/bvh.h) for rays that start at `origins`:
// for each origin, the way down from the root through the boxes that hold it and the siblings met
// on it, which lib/bvh.glsl's sgb_bvh_start_on_path reads instead of descending per ray.
std::vector<gpu::BvhChild> bvh_origin_path_texels(const Bvh& bvh, std::span<const glm::vec3> origins);

// Throws sgb::InputError for non-finite positions or out-of-range indices, sgb::Error when Embree
// fails or the tree is deeper than SGB_BVH_MAX_DEPTH. An empty triangle list gives a root with two
// empty children (every ray misses).
Bvh build_bvh(std::span<const glm::vec3> positions, std::span<const glm::uvec3> triangles,
              const BvhBuildOptions& options = {});

}  // namespace sgb
