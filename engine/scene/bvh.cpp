#include "scene/bvh.h"

#include <embree3/rtcore.h>
#include <embree3/rtcore_builder.h>
#include <fmt/format.h>

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>
#include <initializer_list>
#include <limits>
#include <unordered_map>

#include "core/error.h"

namespace sgb {

namespace {

// The builder's intermediate tree lives in Embree's thread-local allocator (freed with the RTCBVH).
// Child bounds are kept in the parent: Embree may call set-bounds before set-children.
struct BuildNode {
  bool leaf = false;
};
struct BuildInner : BuildNode {
  BuildNode* children[2] = {nullptr, nullptr};
  RTCBounds bounds[2] = {};
};
struct BuildLeaf : BuildNode {
  uint32_t count = 0;
  uint32_t triangles[1];  // `count` entries follow (allocated with the leaf)
};

struct BuildInput {
  std::span<const glm::vec3> positions;
  std::span<const glm::uvec3> triangles;
  const TrianglePairs* pairs = nullptr;  // triangle_pairs: the build primitives are its entries
};

void* create_node(RTCThreadLocalAllocator alloc, unsigned int child_count, void*) {
  void* mem = rtcThreadLocalAlloc(alloc, sizeof(BuildInner), 16);
  auto* node = new (mem) BuildInner();
  (void)child_count;  // always 2: maxBranchingFactor is 2
  return node;
}

void set_node_children(void* node_ptr, void** children, unsigned int child_count, void*) {
  auto* node = static_cast<BuildInner*>(node_ptr);
  for (unsigned i = 0; i < child_count && i < 2; ++i) node->children[i] = static_cast<BuildNode*>(children[i]);
}

void set_node_bounds(void* node_ptr, const RTCBounds** bounds, unsigned int child_count, void*) {
  auto* node = static_cast<BuildInner*>(node_ptr);
  for (unsigned i = 0; i < child_count && i < 2; ++i) node->bounds[i] = *bounds[i];
}

void* create_leaf(RTCThreadLocalAllocator alloc, const RTCBuildPrimitive* prims, size_t count, void*) {
  const size_t bytes = sizeof(BuildLeaf) + sizeof(uint32_t) * (count > 0 ? count - 1 : 0);
  void* mem = rtcThreadLocalAlloc(alloc, bytes, 16);
  auto* leaf = new (mem) BuildLeaf();
  leaf->leaf = true;
  leaf->count = uint32_t(count);
  for (size_t i = 0; i < count; ++i) leaf->triangles[i] = prims[i].primID;
  return leaf;
}

// Spatial splits: the part of a triangle on each side of the plane, grown into the boxes.
void clip_triangle(const glm::vec3 (&v)[3], unsigned int dim, float pos, glm::vec3& lmin, glm::vec3& lmax, glm::vec3& rmin,
                   glm::vec3& rmax) {
  for (int i = 0; i < 3; ++i) {
    const glm::vec3& a = v[i];
    const glm::vec3& b = v[(i + 1) % 3];
    if (a[dim] <= pos) lmin = glm::min(lmin, a), lmax = glm::max(lmax, a);
    if (a[dim] >= pos) rmin = glm::min(rmin, a), rmax = glm::max(rmax, a);
    if ((a[dim] < pos && b[dim] > pos) || (a[dim] > pos && b[dim] < pos)) {
      const float t = (pos - a[dim]) / (b[dim] - a[dim]);
      glm::vec3 p = a + (b - a) * t;
      p[dim] = pos;
      lmin = glm::min(lmin, p), lmax = glm::max(lmax, p);
      rmin = glm::min(rmin, p), rmax = glm::max(rmax, p);
    }
  }
}

// The reference's triangle (or pair) on each side, clipped to the reference's current bounds (a
// reference may already be a piece of it).
void split_primitive(const RTCBuildPrimitive* prim, unsigned int dim, float pos, RTCBounds* left_out, RTCBounds* right_out,
                     void* user) {
  const auto& in = *static_cast<const BuildInput*>(user);
  glm::vec3 lmin(std::numeric_limits<float>::infinity()), lmax(-std::numeric_limits<float>::infinity());
  glm::vec3 rmin = lmin, rmax = lmax;
  if (in.pairs) {
    const glm::uvec4 q = in.pairs->vertices[prim->primID];
    const glm::vec3 first[3] = {in.positions[q.x], in.positions[q.y], in.positions[q.z]};
    clip_triangle(first, dim, pos, lmin, lmax, rmin, rmax);
    if (q.w != q.z) {
      const glm::vec3 second[3] = {in.positions[q.x], in.positions[q.z], in.positions[q.w]};
      clip_triangle(second, dim, pos, lmin, lmax, rmin, rmax);
    }
  } else {
    const glm::uvec3 tri = in.triangles[prim->primID];
    const glm::vec3 v[3] = {in.positions[tri.x], in.positions[tri.y], in.positions[tri.z]};
    clip_triangle(v, dim, pos, lmin, lmax, rmin, rmax);
  }
  const glm::vec3 pmin(prim->lower_x, prim->lower_y, prim->lower_z), pmax(prim->upper_x, prim->upper_y, prim->upper_z);
  lmin = glm::max(lmin, pmin), lmax = glm::min(lmax, pmax);
  rmin = glm::max(rmin, pmin), rmax = glm::min(rmax, pmax);
  lmax[dim] = std::min(lmax[dim], pos);
  rmin[dim] = std::max(rmin[dim], pos);
  *left_out = RTCBounds{lmin.x, lmin.y, lmin.z, 0.0f, lmax.x, lmax.y, lmax.z, 0.0f};
  *right_out = RTCBounds{rmin.x, rmin.y, rmin.z, 0.0f, rmax.x, rmax.y, rmax.z, 0.0f};
}

double half_area(const glm::vec3& lo, const glm::vec3& hi) {
  const glm::dvec3 d = glm::max(glm::dvec3(hi) - glm::dvec3(lo), glm::dvec3(0.0));
  return d.x * d.y + d.y * d.z + d.z * d.x;
}

// Child boxes on a 16-bit grid over the scene's bounds, rounded outwards by one extra step so that
// the shaders' float decode (origin + q * scale, fused or not) never lands inside the true box.
struct Quantizer {
  glm::vec3 origin{0.0f}, scale{1.0f};

  static constexpr uint32_t kMax = 65535;

  Quantizer() = default;
  Quantizer(glm::vec3 lo, glm::vec3 hi) : origin(lo) {
    const glm::vec3 size = hi - lo;
    const float largest = std::max({size.x, size.y, size.z, 1e-20f});
    for (int a = 0; a < 3; ++a) {
      scale[a] = std::max(size[a], largest * 1e-6f) / float(kMax - 4);
      // Grow the step until the top of the grid covers the scene (float rounding at large offsets).
      while (decode_min(kMax - 2, a) < hi[a]) scale[a] *= 1.0001f;
    }
  }
  // The smallest and largest value the shaders may compute for grid value q.
  float decode_min(uint32_t q, int a) const {
    const float separate = origin[a] + float(q) * scale[a];
    const float fused = std::fma(float(q), scale[a], origin[a]);
    return std::min(separate, fused);
  }
  float decode_max(uint32_t q, int a) const {
    const float separate = origin[a] + float(q) * scale[a];
    const float fused = std::fma(float(q), scale[a], origin[a]);
    return std::max(separate, fused);
  }
  uint32_t quantize_lo(float v, int a) const {
    double q = std::floor((double(v) - origin[a]) / scale[a]) - 1.0;
    uint32_t r = uint32_t(std::clamp(q, 0.0, double(kMax)));
    while (r > 0 && decode_max(r, a) > v) --r;
    return r;
  }
  uint32_t quantize_hi(float v, int a) const {
    double q = std::ceil((double(v) - origin[a]) / scale[a]) + 1.0;
    uint32_t r = uint32_t(std::clamp(q, 0.0, double(kMax)));
    while (r < kMax && decode_min(r, a) < v) ++r;
    return r;
  }
};

struct Flattener {
  const BuildInput& in;
  Bvh& bvh;
  const BvhBuildOptions& options;
  Quantizer quantizer;
  double root_area = 1.0;

  static float bits(uint32_t u) { return std::bit_cast<float>(u); }

  uint32_t emit_leaf(const BuildLeaf* leaf) {
    ++bvh.stats.leaf_count;
    if (in.pairs) {
      const uint32_t first = uint32_t(bvh.triangles.size() / 2);
      for (uint32_t i = 0; i < leaf->count; ++i) {
        const glm::uvec4 q = in.pairs->vertices[leaf->triangles[i]];
        const glm::uvec2 id = in.pairs->ids[leaf->triangles[i]];
        const glm::vec4 a(in.positions[q.x], bits(id.x)), c(in.positions[q.z], 0.0f);
        bvh.triangles.push_back(gpu::BvhTriangle{a, glm::vec4(in.positions[q.y], 0.0f), c});
        bvh.triangles.push_back(gpu::BvhTriangle{glm::vec4(glm::vec3(a), bits(id.y)), c, glm::vec4(in.positions[q.w], 0.0f)});
        bvh.stats.triangle_references += id.y == SGB_BVH_INVALID ? 1u : 2u;
      }
      bvh.stats.pair_references += leaf->count;
      return first;
    }
    bvh.stats.triangle_references += leaf->count;
    const uint32_t first = uint32_t(bvh.triangles.size());
    for (uint32_t i = 0; i < leaf->count; ++i) {
      const uint32_t id = leaf->triangles[i];
      const glm::uvec3 t = in.triangles[id];
      bvh.triangles.push_back(gpu::BvhTriangle{glm::vec4(in.positions[t.x], bits(id)), glm::vec4(in.positions[t.y], 0.0f),
                                               glm::vec4(in.positions[t.z], 0.0f)});
    }
    return first;
  }

  void set_child(gpu::BvhNode& n, int side, const glm::vec3& lo, const glm::vec3& hi, uint32_t index, uint32_t count) {
    gpu::BvhChild& c = side == 0 ? n.left : n.right;
    if (index == SGB_BVH_INVALID) {
      c = gpu::BvhChild{0u, 0u, 0u, SGB_BVH_INVALID};
      return;
    }
    uint32_t q[6];
    for (int a = 0; a < 3; ++a) q[a] = quantizer.quantize_lo(lo[a], a), q[3 + a] = quantizer.quantize_hi(hi[a], a);
    c.lo_xy = q[0] | q[1] << 16;
    c.lo_z_hi_x = q[2] | q[3] << 16;
    c.hi_yz = q[4] | q[5] << 16;
    c.ref = index | count << SGB_BVH_COUNT_SHIFT;
  }

  // Emits `node` (an inner node) at index `index`; its subtrees follow depth-first, left first.
  void emit_inner(const BuildInner* node, uint32_t index, uint32_t depth) {
    if (depth > SGB_BVH_MAX_DEPTH)
      throw Error(fmt::format("BVH build: tree deeper than the traversal stack ({} levels); the scene has too many "
                              "coincident triangles",
                              SGB_BVH_MAX_DEPTH));
    bvh.stats.max_depth = std::max(bvh.stats.max_depth, depth);
    // A node's inner children are stored side by side, so that a pair fills one 64-byte cache line
    // (the header and the root fill the first): a ray that visits both reads one line. A pair with
    // one inner child keeps the second slot as padding.
    const bool inner[2] = {!node->children[0]->leaf, !node->children[1]->leaf};
    uint32_t child_index[2] = {SGB_BVH_INVALID, SGB_BVH_INVALID};
    if (inner[0] || inner[1]) {
      const uint32_t first = uint32_t(bvh.nodes.size());
      bvh.nodes.resize(first + 2);
      if (inner[0]) child_index[0] = first;
      if (inner[1]) child_index[1] = inner[0] ? first + 1 : first;
      if (!(inner[0] && inner[1]))
        for (int side = 0; side < 2; ++side) set_child(bvh.nodes[first + 1], side, {}, {}, SGB_BVH_INVALID, 0);
    }
    for (int side = 0; side < 2; ++side) {
      const RTCBounds& b = node->bounds[side];
      const glm::vec3 lo(b.lower_x, b.lower_y, b.lower_z), hi(b.upper_x, b.upper_y, b.upper_z);
      const BuildNode* child = node->children[side];
      if (child->leaf) {
        const auto* leaf = static_cast<const BuildLeaf*>(child);
        const uint32_t first = emit_leaf(leaf);
        set_child(bvh.nodes[index], side, lo, hi, first, leaf->count);
        bvh.stats.sah_cost += half_area(lo, hi) / root_area * options.intersection_cost * leaf->count;
        bvh.stats.max_depth = std::max(bvh.stats.max_depth, depth + 1);
      } else {
        set_child(bvh.nodes[index], side, lo, hi, child_index[side], 0);
        bvh.stats.sah_cost += half_area(lo, hi) / root_area * options.traversal_cost;
      }
    }
    for (int side = 0; side < 2; ++side)
      if (inner[side]) emit_inner(static_cast<const BuildInner*>(node->children[side]), child_index[side], depth + 1);
  }
};

void check_input(std::span<const glm::vec3> positions, std::span<const glm::uvec3> triangles) {
  for (size_t i = 0; i < positions.size(); ++i)
    if (!std::isfinite(positions[i].x) || !std::isfinite(positions[i].y) || !std::isfinite(positions[i].z))
      throw InputError(fmt::format("BVH build: position {} is not finite ({}, {}, {})", i, positions[i].x, positions[i].y,
                                   positions[i].z));
  for (size_t i = 0; i < triangles.size(); ++i)
    for (int k = 0; k < 3; ++k)
      if (triangles[i][k] >= positions.size())
        throw InputError(fmt::format("BVH build: triangle {} uses vertex {}, past the {} positions", i, triangles[i][k],
                                     positions.size()));
  if (triangles.size() * 2 >= SGB_BVH_INDEX_MASK)
    throw InputError(fmt::format("BVH build: {} triangles is more than the layout's 32-bit ids allow", triangles.size()));
}

}  // namespace

std::vector<gpu::BvhTriangle> bvh_rotated_triangles(const Bvh& bvh) {
  std::vector<gpu::BvhTriangle> out;
  out.reserve(bvh.triangles.size() * 3);
  const auto rotate = [](const glm::vec4& v, int k) { return glm::vec4(v[(k + 1) % 3], v[(k + 2) % 3], v[k], v.w); };
  for (const gpu::BvhTriangle& t : bvh.triangles)
    for (int k = 0; k < 3; ++k) out.push_back({rotate(t.v0, k), rotate(t.v1, k), rotate(t.v2, k)});
  return out;
}

std::vector<gpu::BvhTriangle> bvh_rotated_triangle_pairs(const Bvh& bvh) {
  if (!bvh.triangle_pairs) throw Error("bvh_rotated_triangle_pairs: the BVH was not built with triangle_pairs");
  std::vector<gpu::BvhTriangle> out;
  out.reserve(bvh.triangles.size() / 2 * 3);
  const auto rotate = [](const glm::vec4& v, int k) { return glm::vec3(v[(k + 1) % 3], v[(k + 2) % 3], v[k]); };
  for (size_t i = 0; i + 1 < bvh.triangles.size(); i += 2) {
    const gpu::BvhTriangle& first = bvh.triangles[i];
    const gpu::BvhTriangle& second = bvh.triangles[i + 1];
    for (int k = 0; k < 3; ++k) {
      const glm::vec3 a = rotate(first.v0, k), b = rotate(first.v1, k), c = rotate(first.v2, k), d = rotate(second.v2, k);
      out.push_back({glm::vec4(a, b.x), glm::vec4(b.y, b.z, c.x, c.y), glm::vec4(c.z, d)});
    }
  }
  return out;
}

namespace {

// pair_triangles on input already checked (build_bvh checks it first).
TrianglePairs pair_checked_triangles(std::span<const glm::vec3> positions, std::span<const glm::uvec3> triangles) {
  // Weld: one id per distinct position (bit pattern), so that seams with split vertices pair too.
  std::vector<uint32_t> weld(positions.size());
  {
    struct Key {
      uint32_t x, y, z;
      bool operator==(const Key&) const = default;
    };
    struct Hash {
      size_t operator()(const Key& k) const {
        return size_t(k.x) * 0x9E3779B97F4A7C15ull ^ size_t(k.y) * 0xC2B2AE3D27D4EB4Full ^ size_t(k.z) * 0x165667B19E3779F9ull;
      }
    };
    std::unordered_map<Key, uint32_t, Hash> ids;
    ids.reserve(positions.size());
    for (size_t i = 0; i < positions.size(); ++i) {
      const Key k{std::bit_cast<uint32_t>(positions[i].x), std::bit_cast<uint32_t>(positions[i].y),
                  std::bit_cast<uint32_t>(positions[i].z)};
      weld[i] = ids.emplace(k, uint32_t(ids.size())).first->second;
    }
  }
  // Edges of the triangles that are not degenerate after welding, grouped by their two ends.
  struct Edge {
    uint64_t key;
    uint32_t triangle;
    uint32_t side;  // the edge runs from vertex `side` to vertex side + 1 (mod 3)
  };
  std::vector<Edge> edges;
  edges.reserve(triangles.size() * 3);
  const auto welded = [&](uint32_t t, uint32_t k) { return weld[triangles[t][k % 3]]; };
  for (uint32_t t = 0; t < triangles.size(); ++t) {
    if (welded(t, 0) == welded(t, 1) || welded(t, 1) == welded(t, 2) || welded(t, 2) == welded(t, 0)) continue;
    for (uint32_t k = 0; k < 3; ++k) {
      const uint32_t p = welded(t, k), q = welded(t, k + 1);
      edges.push_back({uint64_t(std::min(p, q)) << 32 | std::max(p, q), t, k});
    }
  }
  std::sort(edges.begin(), edges.end(), [](const Edge& x, const Edge& y) {
    return x.key != y.key ? x.key < y.key : x.triangle < y.triangle;
  });
  // Each triangle's three edges as [begin, end) ranges of `edges`.
  std::vector<glm::uvec2> range(size_t(triangles.size()) * 3, glm::uvec2(0u));
  for (size_t e = 0; e < edges.size();) {
    size_t end = e;
    while (end < edges.size() && edges[end].key == edges[e].key) ++end;
    for (size_t k = e; k < end; ++k) range[size_t(edges[k].triangle) * 3 + edges[k].side] = glm::uvec2(uint32_t(e), uint32_t(end));
    e = end;
  }
  const auto box_area = [&](std::initializer_list<uint32_t> vertices) {
    glm::vec3 lo(std::numeric_limits<float>::infinity()), hi(-std::numeric_limits<float>::infinity());
    for (uint32_t v : vertices) lo = glm::min(lo, positions[v]), hi = glm::max(hi, positions[v]);
    return half_area(lo, hi);
  };
  TrianglePairs out;
  out.vertices.reserve(triangles.size());
  out.ids.reserve(triangles.size());
  std::vector<bool> taken(triangles.size(), false);
  for (uint32_t t = 0; t < triangles.size(); ++t) {
    if (taken[t]) continue;
    taken[t] = true;
    const glm::uvec3 v = triangles[t];
    const double own = box_area({v.x, v.y, v.z});
    double best_area = std::numeric_limits<double>::infinity();
    uint32_t best = SGB_BVH_INVALID, best_side = 0, best_d = 0;
    for (uint32_t k = 0; k < 3; ++k) {
      const glm::uvec2 r = range[size_t(t) * 3 + k];
      for (uint32_t e = r.x; e < r.y; ++e) {
        const uint32_t s = edges[e].triangle;
        if (taken[s]) continue;
        const uint32_t d = triangles[s][(edges[e].side + 2) % 3];
        const double area = box_area({v.x, v.y, v.z, d});
        const glm::uvec3 w = triangles[s];
        if (area < best_area && area <= own + box_area({w.x, w.y, w.z}))
          best_area = area, best = s, best_side = k, best_d = d;
      }
    }
    // Rotated so that the shared edge is (c, a): a = v[k + 1], b = v[k + 2], c = v[k].
    const uint32_t k = best == SGB_BVH_INVALID ? 0u : best_side;
    const uint32_t a = v[(k + 1) % 3], b = v[(k + 2) % 3], c = v[k];
    if (best == SGB_BVH_INVALID) {
      out.vertices.push_back(glm::uvec4(a, b, c, c));
      out.ids.push_back(glm::uvec2(t, SGB_BVH_INVALID));
    } else {
      taken[best] = true;
      out.vertices.push_back(glm::uvec4(a, b, c, best_d));
      out.ids.push_back(glm::uvec2(t, best));
    }
  }
  return out;
}

}  // namespace

TrianglePairs pair_triangles(std::span<const glm::vec3> positions, std::span<const glm::uvec3> triangles) {
  check_input(positions, triangles);
  return pair_checked_triangles(positions, triangles);
}

std::vector<uint32_t> bvh_node_texels(const Bvh& bvh) {
  std::vector<uint32_t> out((sizeof(gpu::BvhHeader) + bvh.nodes.size() * sizeof(gpu::BvhNode)) / 4);
  std::memcpy(out.data(), &bvh.header, sizeof(gpu::BvhHeader));
  std::memcpy(out.data() + sizeof(gpu::BvhHeader) / 4, bvh.nodes.data(), bvh.nodes.size() * sizeof(gpu::BvhNode));
  return out;
}

namespace {

// A child's box corners in grid units, as lib/bvh_records.glsl's sgb_child_lo / sgb_child_hi.
void child_grid_box(const gpu::BvhChild& c, glm::vec3& qlo, glm::vec3& qhi) {
  qlo = glm::vec3(float(c.lo_xy & 0xFFFFu), float(c.lo_xy >> 16), float(c.lo_z_hi_x & 0xFFFFu));
  qhi = glm::vec3(float(c.lo_z_hi_x >> 16), float(c.hi_yz & 0xFFFFu), float(c.hi_yz >> 16));
}

}  // namespace

void bvh_child_bounds(const gpu::BvhHeader& h, const gpu::BvhChild& c, glm::vec3& lo, glm::vec3& hi) {
  glm::vec3 qlo, qhi;
  child_grid_box(c, qlo, qhi);
  lo = glm::vec3(h.origin) + qlo * glm::vec3(h.scale);
  hi = glm::vec3(h.origin) + qhi * glm::vec3(h.scale);
}

std::vector<gpu::BvhChild> bvh_origin_path_texels(const Bvh& bvh, std::span<const glm::vec3> origins) {
  std::vector<gpu::BvhChild> texels(origins.size());
  const glm::vec3 grid_origin(bvh.header.origin), grid_scale(bvh.header.scale);
  const auto inner = [](uint32_t ref) { return ref != SGB_BVH_INVALID && (ref >> SGB_BVH_COUNT_SHIFT) == 0u; };
  // The shader's containment test (sgb_child_contains), in grid units.
  const auto contains = [](const gpu::BvhChild& c, glm::vec3 p) {
    glm::vec3 lo, hi;
    child_grid_box(c, lo, hi);
    return c.ref != SGB_BVH_INVALID && glm::all(glm::greaterThanEqual(p, lo)) && glm::all(glm::lessThanEqual(p, hi));
  };
  for (size_t v = 0; v < origins.size(); ++v) {
    const glm::vec3 p = (origins[v] - grid_origin) / grid_scale;
    const uint32_t first = uint32_t(texels.size());
    uint32_t cur = bvh.nodes.empty() ? SGB_BVH_INVALID : 0u;
    while (inner(cur)) {
      const gpu::BvhNode& node = bvh.nodes[cur];
      const bool in_left = contains(node.left, p), in_right = contains(node.right, p);
      if (!in_left && !in_right) break;
      const gpu::BvhChild& other = in_left ? node.right : node.left;
      if (other.ref != SGB_BVH_INVALID) texels.push_back(other);
      cur = in_left ? node.left.ref : node.right.ref;
    }
    texels[v] = gpu::BvhChild{first, uint32_t(texels.size()) - first, cur, 0u};
  }
  return texels;
}

Bvh build_bvh(std::span<const glm::vec3> positions, std::span<const glm::uvec3> triangles, const BvhBuildOptions& options) {
  check_input(positions, triangles);
  const auto start = std::chrono::steady_clock::now();
  Bvh bvh;
  bvh.triangle_pairs = options.triangle_pairs;
  constexpr float kInf = std::numeric_limits<float>::infinity();

  if (triangles.empty()) {
    // Two empty children: count 0 and an invalid ref, which the traversal never follows.
    gpu::BvhNode root{};
    root.left = root.right = gpu::BvhChild{0u, 0u, 0u, SGB_BVH_INVALID};
    bvh.nodes.push_back(root);
    bvh.header = gpu::BvhHeader{glm::vec4(0.0f), glm::vec4(1.0f, 1.0f, 1.0f, 0.0f)};
    bvh.stats.node_count = 1;
    bvh.stats.max_depth = 1;
    return bvh;
  }

  // One build primitive per triangle (or pair); spare capacity for the references spatial splits
  // create.
  TrianglePairs pairs;
  if (options.triangle_pairs) pairs = pair_checked_triangles(positions, triangles);
  const size_t primitives = options.triangle_pairs ? pairs.vertices.size() : triangles.size();
  const bool splits = options.quality == BvhQuality::High;
  const size_t capacity = splits ? size_t(double(primitives) * std::max(1.0f, options.split_capacity)) : primitives;
  std::vector<RTCBuildPrimitive> prims(capacity);
  glm::vec3 scene_min(kInf), scene_max(-kInf);
  for (size_t i = 0; i < primitives; ++i) {
    const glm::uvec4 t = options.triangle_pairs ? pairs.vertices[i] : glm::uvec4(triangles[i], triangles[i].z);
    const glm::vec3 lo = glm::min(glm::min(positions[t.x], positions[t.y]), glm::min(positions[t.z], positions[t.w]));
    const glm::vec3 hi = glm::max(glm::max(positions[t.x], positions[t.y]), glm::max(positions[t.z], positions[t.w]));
    prims[i] = RTCBuildPrimitive{lo.x, lo.y, lo.z, 0u, hi.x, hi.y, hi.z, uint32_t(i)};
    scene_min = glm::min(scene_min, lo);
    scene_max = glm::max(scene_max, hi);
  }

  RTCDevice device = rtcNewDevice(nullptr);
  if (!device) throw Error(fmt::format("BVH build: rtcNewDevice failed (Embree error {})", int(rtcGetDeviceError(nullptr))));
  RTCBVH rtc_bvh = rtcNewBVH(device);
  BuildInput input{positions, triangles, options.triangle_pairs ? &pairs : nullptr};

  RTCBuildArguments args = rtcDefaultBuildArguments();
  args.byteSize = sizeof(args);
  args.buildQuality = options.quality == BvhQuality::Low      ? RTC_BUILD_QUALITY_LOW
                      : options.quality == BvhQuality::Medium ? RTC_BUILD_QUALITY_MEDIUM
                                                              : RTC_BUILD_QUALITY_HIGH;
  args.buildFlags = RTC_BUILD_FLAG_NONE;
  args.maxBranchingFactor = 2;
  args.maxDepth = SGB_BVH_MAX_DEPTH - 2;
  args.sahBlockSize = 1;
  args.minLeafSize = 1;
  args.maxLeafSize = std::clamp(options.max_leaf_size, 1u, SGB_BVH_MAX_LEAF);
  args.traversalCost = options.traversal_cost;
  args.intersectionCost = options.intersection_cost;
  args.bvh = rtc_bvh;
  args.primitives = prims.data();
  args.primitiveCount = primitives;
  args.primitiveArrayCapacity = capacity;
  args.createNode = create_node;
  args.setNodeChildren = set_node_children;
  args.setNodeBounds = set_node_bounds;
  args.createLeaf = create_leaf;
  args.splitPrimitive = splits ? split_primitive : nullptr;
  args.buildProgress = nullptr;
  args.userPtr = &input;

  auto* root = static_cast<BuildNode*>(rtcBuildBVH(&args));
  const RTCError err = rtcGetDeviceError(device);
  try {
    if (!root || err != RTC_ERROR_NONE) throw Error(fmt::format("BVH build: rtcBuildBVH failed (Embree error {})", int(err)));
    Flattener flat{input, bvh, options, Quantizer(scene_min, scene_max), half_area(scene_min, scene_max)};
    bvh.header = gpu::BvhHeader{glm::vec4(flat.quantizer.origin, 0.0f), glm::vec4(flat.quantizer.scale, 0.0f)};
    if (flat.root_area <= 0.0) flat.root_area = 1.0;
    bvh.nodes.emplace_back();
    if (root->leaf) {
      // A tiny scene: the root's left child is the leaf, the right one empty.
      const auto* leaf = static_cast<const BuildLeaf*>(root);
      flat.set_child(bvh.nodes[0], 0, scene_min, scene_max, flat.emit_leaf(leaf), leaf->count);
      flat.set_child(bvh.nodes[0], 1, glm::vec3(kInf), glm::vec3(-kInf), SGB_BVH_INVALID, 0);
      bvh.stats.sah_cost = options.traversal_cost + options.intersection_cost * leaf->count;
      bvh.stats.max_depth = 2;
    } else {
      bvh.stats.sah_cost = options.traversal_cost;
      flat.emit_inner(static_cast<const BuildInner*>(root), 0, 1);
    }
  } catch (...) {
    rtcReleaseBVH(rtc_bvh);
    rtcReleaseDevice(device);
    throw;
  }
  rtcReleaseBVH(rtc_bvh);
  rtcReleaseDevice(device);

  bvh.bounds_min = scene_min;
  bvh.bounds_max = scene_max;
  bvh.stats.node_count = uint32_t(bvh.nodes.size());
  bvh.stats.build_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return bvh;
}

}  // namespace sgb
