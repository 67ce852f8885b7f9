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
  // Leaves hold triangle pairs (pair_triangles) instead of triangles: max_leaf_size and the
  // leaf counts are then in pairs. Only shaders that define SGB_BVH_TRIANGLE_PAIRS (bake-maps) can
  // traverse such a tree (lib/bvh.glsl).
  bool triangle_pairs = false;
};

struct BvhStats {
  uint32_t node_count = 0;
  uint32_t leaf_count = 0;
  uint32_t triangle_references = 0;  // > triangles when spatial splits duplicated some
  uint32_t pair_references = 0;      // triangle_pairs: leaf entries (pairs and lone triangles)
  uint32_t max_depth = 0;            // root = depth 1
  double sah_cost = 0.0;             // expected cost of a random ray through the root's box
  double build_ms = 0.0;
};

struct Bvh {
  gpu::BvhHeader header;                    // the quantization grid of the child boxes
  std::vector<gpu::BvhNode> nodes;          // nodes[0] is the root
  // Leaf order. With triangle_pairs, leaf entry i is triangles 2i and 2i + 1: (a, b, c) and
  // (a, c, d), sharing the edge (c, a); a lone triangle's second is (a, c, c) with the id
  // SGB_BVH_INVALID, which no ray hits.
  std::vector<gpu::BvhTriangle> triangles;
  bool triangle_pairs = false;
  glm::vec3 bounds_min{0.0f}, bounds_max{0.0f};
  BvhStats stats;
};

// The node texel buffer's contents: the header, then the nodes (shared/bvh.h).
std::vector<uint32_t> bvh_node_texels(const Bvh& bvh);

// The triangles (leaf order) three times each, for shaders that define SGB_BVH_ROTATED_TRIANGLES
// (lib/bvh.glsl): entry 3 i + k is triangle i with its vertices' components rotated to the order
// (k + 1, k + 2, k) mod 3; the id stays in v0.w.
std::vector<gpu::BvhTriangle> bvh_rotated_triangles(const Bvh& bvh);

// For a BVH built with triangle_pairs, the table that SGB_BVH_TRIANGLE_PAIRS shaders read: entry
// 3 i + k is leaf entry i's four vertices a, b, c, d with their components rotated as in
// bvh_rotated_triangles, packed a.xyz b.x | b.yz c.xy | c.z d.xyz (no ids).
std::vector<gpu::BvhTriangle> bvh_rotated_triangle_pairs(const Bvh& bvh);

// Triangles that share an edge, matched greedily in index order (vertices welded by exact position;
// the partner across an edge that gives the smallest box, and only when that box's surface is no
// more than the two triangles' boxes together): entry (a, b, c, d) is triangles (a, b, c) and
// (a, c, d) as position indices (the first a rotation of its scene triangle's order, the second
// in either winding: both faces count), and `ids` their scene triangle ids; degenerate triangles
// (a repeated vertex after welding) stay alone. A triangle left alone is (a, b, c, c), second id
// SGB_BVH_INVALID. Every triangle appears exactly once. Bad input: as build_bvh.
struct TrianglePairs {
  std::vector<glm::uvec4> vertices;
  std::vector<glm::uvec2> ids;
};
TrianglePairs pair_triangles(std::span<const glm::vec3> positions, std::span<const glm::uvec3> triangles);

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
