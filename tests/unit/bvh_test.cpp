// The host BVH builder (engine/scene/bvh.cpp, layout shaders/shared/bvh.h): the flat tree is
// walked node by node on the paper scene, the procedural scene and small adversarial soups, and
// every property the traversal relies on is checked: each triangle is referenced, each leaf box
// (decoded exactly as the shaders decode it) covers its triangles (with spatial splits: the
// leaves that reference a triangle cover all of it between them), each inner box covers its
// children, counts, depth and indices are in range, and the stats say what the tree holds. Also
// the edge cases (empty scene, one triangle, bad input) and the quantization at a large offset.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "core/error.h"
#include "support/test_helpers.h"
#include "scene/bvh.h"
#include "scene/ray_sets.h"
#include "scene/scene.h"

namespace sgb {
namespace {

using test::thrown_message;
using test::WarningCapture;

constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

std::string str(glm::vec3 v) { return fmt::format("({:.9g}, {:.9g}, {:.9g})", v.x, v.y, v.z); }

struct Box {
  glm::vec3 lo{kInf}, hi{-kInf};
  bool contains(glm::vec3 p) const { return glm::all(glm::lessThanEqual(lo, p)) && glm::all(glm::lessThanEqual(p, hi)); }
  bool contains(const Box& b) const { return contains(b.lo) && contains(b.hi); }
  std::string describe() const { return fmt::format("[{}, {}]", str(lo), str(hi)); }
};

Box decode(const Bvh& bvh, const gpu::BvhChild& c) {
  Box b;
  bvh_child_bounds(bvh.header, c, b.lo, b.hi);
  return b;
}

// The box the shaders may compute for a child when the compiler does or does not fuse
// origin + q * scale into one FMA: the smallest box either way (bvh_child_bounds is the plain one).
Box decode_smallest(const Bvh& bvh, const gpu::BvhChild& c) {
  const uint32_t q[6] = {c.lo_xy & 0xFFFFu, c.lo_xy >> 16, c.lo_z_hi_x & 0xFFFFu, c.lo_z_hi_x >> 16, c.hi_yz & 0xFFFFu,
                         c.hi_yz >> 16};
  Box b;
  for (int a = 0; a < 3; ++a) {
    const float o = bvh.header.origin[a], s = bvh.header.scale[a];
    const float lo_plain = o + float(q[a]) * s, lo_fused = std::fma(float(q[a]), s, o);
    const float hi_plain = o + float(q[3 + a]) * s, hi_fused = std::fma(float(q[3 + a]), s, o);
    b.lo[a] = std::max(lo_plain, lo_fused);
    b.hi[a] = std::min(hi_plain, hi_fused);
  }
  return b;
}

uint32_t scene_id(const gpu::BvhTriangle& t) { return std::bit_cast<uint32_t>(t.v0.w); }

// Points of the triangle: a barycentric grid of order 4 (the vertices, points on every edge, the
// inside), so that a triangle cut by spatial splits is checked piece by piece, not only at its
// corners.
std::vector<glm::vec3> triangle_samples(glm::vec3 a, glm::vec3 b, glm::vec3 c) {
  std::vector<glm::vec3> out = {a, b, c};
  constexpr int n = 4;
  for (int i = 0; i <= n; ++i)
    for (int j = 0; i + j <= n; ++j) {
      const int k = n - i - j;
      if ((i == n) || (j == n) || (k == n)) continue;  // the vertices, exactly, above
      out.push_back((float(i) * a + float(j) * b + float(k) * c) / float(n));
    }
  return out;
}

// Collects every problem (up to a cap, counting the rest), so that one failure shows them all.
struct Problems {
  std::vector<std::string> list;
  uint64_t count = 0;
  template <class... Args>
  void add(fmt::format_string<Args...> f, Args&&... args) {
    if (count++ < 20) list.push_back(fmt::format(f, std::forward<Args>(args)...));
  }
  std::string describe() const {
    std::string s = fmt::format("{} problems:\n", count);
    for (const std::string& p : list) s += "  " + p + "\n";
    if (count > list.size()) s += fmt::format("  ... and {} more\n", count - list.size());
    return s;
  }
};

struct TreeShape {
  uint32_t leaves = 0, inner_nodes = 0, max_depth = 0;
};

// Walks the whole tree from the root and checks every property the traversal relies on.
Problems check_bvh(const Bvh& bvh, std::span<const glm::vec3> positions, std::span<const glm::uvec3> triangles,
                   const BvhBuildOptions& options, TreeShape* shape_out = nullptr) {
  Problems p;
  const bool splits = options.quality == BvhQuality::High;
  const uint32_t max_leaf = std::min(options.max_leaf_size, SGB_BVH_MAX_LEAF);
  if (bvh.nodes.empty()) {
    p.add("no root node");
    return p;
  }
  std::vector<uint8_t> node_seen(bvh.nodes.size(), 0), slot_seen(bvh.triangles.size(), 0);
  std::vector<std::vector<Box>> leaf_boxes(triangles.size());  // per scene triangle
  TreeShape shape;
  node_seen[0] = 1;

  struct Entry {
    uint32_t node, depth;
    Box box;  // the node's own box, as its parent stores it (the root: none)
    bool has_box;
  };
  std::vector<Entry> stack = {{0, 1, Box{}, false}};
  while (!stack.empty()) {
    const Entry e = stack.back();
    stack.pop_back();
    ++shape.inner_nodes;
    shape.max_depth = std::max(shape.max_depth, e.depth);
    if (e.depth > SGB_BVH_MAX_DEPTH)
      p.add("node {} at depth {}, deeper than the traversal stack ({})", e.node, e.depth, SGB_BVH_MAX_DEPTH);
    const gpu::BvhNode& n = bvh.nodes[e.node];
    for (int side = 0; side < 2; ++side) {
      const gpu::BvhChild& c = side == 0 ? n.left : n.right;
      const char* side_name = side == 0 ? "left" : "right";
      if (c.ref == SGB_BVH_INVALID) {
        // Empty children exist only under the root: both in an empty scene, the right one when
        // the root's left child is a leaf.
        const bool root_leaf_case = e.node == 0 && side == 1 && n.left.ref != SGB_BVH_INVALID &&
                                    (n.left.ref >> SGB_BVH_COUNT_SHIFT) > 0;
        const bool empty_scene = e.node == 0 && triangles.empty();
        if (!root_leaf_case && !empty_scene) p.add("node {}: the {} child is empty", e.node, side_name);
        continue;
      }
      const Box box = decode(bvh, c);
      if (!glm::all(glm::lessThanEqual(box.lo, box.hi)))
        p.add("node {}: the {} child's box {} is inverted", e.node, side_name, box.describe());
      if (e.has_box && !e.box.contains(box))
        p.add("node {}: the {} child's box {} pokes out of the node's box {}", e.node, side_name, box.describe(),
              e.box.describe());
      const uint32_t index = c.ref & SGB_BVH_INDEX_MASK, count = c.ref >> SGB_BVH_COUNT_SHIFT;
      if (count == 0) {
        if (index == 0 || index >= bvh.nodes.size()) {
          p.add("node {}: the {} child names node {}, outside [1, {})", e.node, side_name, index, bvh.nodes.size());
          continue;
        }
        if (node_seen[index]++) {
          p.add("node {}: the {} child names node {}, which another parent names too", e.node, side_name, index);
          continue;
        }
        stack.push_back({index, e.depth + 1, box, true});
        continue;
      }
      // A leaf.
      ++shape.leaves;
      shape.max_depth = std::max(shape.max_depth, e.depth + 1);
      if (count > max_leaf)
        p.add("node {}: the {} leaf holds {} triangles, more than {}", e.node, side_name, count, max_leaf);
      // With triangle pairs a leaf's entries are pairs, two triangle slots each.
      const uint32_t per_entry = options.triangle_pairs ? 2u : 1u;
      if ((uint64_t(index) + count) * per_entry > bvh.triangles.size()) {
        p.add("node {}: the {} leaf's entries [{}, {}) run past the {} triangle slots in the buffer", e.node, side_name,
              index, uint64_t(index) + count, bvh.triangles.size());
        continue;
      }
      for (uint32_t slot = index * per_entry; slot < (index + count) * per_entry; ++slot) {
        if (slot_seen[slot]++) p.add("triangle slot {} belongs to two leaves", slot);
        const gpu::BvhTriangle& t = bvh.triangles[slot];
        const uint32_t id = scene_id(t);
        const bool second = options.triangle_pairs && slot % 2 == 1;
        if (second) {
          // (a, c, d) after (a, b, c): the shared edge's ends are the first triangle's.
          const gpu::BvhTriangle& first = bvh.triangles[slot - 1];
          if (std::memcmp(&t.v0, &first.v0, 12) != 0 || std::memcmp(&t.v1, &first.v2, 12) != 0)
            p.add("triangle slot {}: the pair's second triangle does not start with the first's a and c", slot);
          if (id == SGB_BVH_INVALID) {
            if (std::memcmp(&t.v2, &t.v1, 12) != 0) p.add("triangle slot {}: a lone triangle's filler has d != c", slot);
            if (!splits && !box.contains(glm::vec3(t.v2)))
              p.add("node {}: the {} leaf's box {} misses vertex d of slot {}", e.node, side_name, box.describe(), slot);
            continue;
          }
        }
        if (id >= triangles.size()) {
          p.add("triangle slot {} names scene triangle {}, past the {} triangles", slot, id, triangles.size());
          continue;
        }
        const glm::vec3 v[3] = {positions[triangles[id].x], positions[triangles[id].y], positions[triangles[id].z]};
        const glm::vec3 stored[3] = {glm::vec3(t.v0), glm::vec3(t.v1), glm::vec3(t.v2)};
        if (options.triangle_pairs) {
          // A pair's triangles are the scene's, rotated (the first) or in any order (the second).
          bool same = false;
          for (int r = 0; r < 3 && !same; ++r)
            for (int mirror = 0; mirror < (second ? 2 : 1) && !same; ++mirror) {
              same = true;
              for (int k = 0; k < 3; ++k) {
                const int from = mirror ? (r + 3 - k) % 3 : (r + k) % 3;
                same = same && std::memcmp(&v[from], &stored[k], sizeof(glm::vec3)) == 0;
              }
            }
          if (!same)
            p.add("triangle slot {} (scene triangle {}): vertices {} {} {}, the scene has {} {} {}", slot, id,
                  str(stored[0]), str(stored[1]), str(stored[2]), str(v[0]), str(v[1]), str(v[2]));
        } else {
          for (int k = 0; k < 3; ++k)
            if (std::memcmp(&v[k], &stored[k], sizeof(glm::vec3)) != 0)
              p.add("triangle slot {} (scene triangle {}): vertex {} is {}, the scene has {}", slot, id, k, str(stored[k]),
                    str(v[k]));
        }
        if (t.v1.w != 0.0f || t.v2.w != 0.0f) p.add("triangle slot {}: the v1.w / v2.w padding is not zero", slot);
        // Without spatial splits a leaf holds whole triangles: its box covers all three vertices.
        if (!splits)
          for (int k = 0; k < 3; ++k)
            if (!box.contains(v[k]))
              p.add("node {}: the {} leaf's box {} misses vertex {} {} of its triangle {}", e.node, side_name,
                    box.describe(), k, str(v[k]), id);
        leaf_boxes[id].push_back(box);
      }
    }
  }

  // The layout (bvh.cpp, emit_inner): a node's inner children are a pair at (c, c + 1) with c odd,
  // so that the pair fills one cache line after the 32-byte header and the root; a lone inner
  // child is at c and c + 1 is padding, a node that no parent names and that has two empty children.
  const auto inner = [](const gpu::BvhChild& c) { return c.ref != SGB_BVH_INVALID && (c.ref >> SGB_BVH_COUNT_SHIFT) == 0; };
  for (size_t i = 0; i < bvh.nodes.size(); ++i) {
    const gpu::BvhNode& n = bvh.nodes[i];
    const uint32_t l = n.left.ref & SGB_BVH_INDEX_MASK, r = n.right.ref & SGB_BVH_INDEX_MASK;
    if (node_seen[i] && (inner(n.left) || inner(n.right))) {
      const uint32_t c = inner(n.left) ? l : r;
      if (c % 2 != 1) p.add("node {}: its children's pair starts at node {}, not at an odd index", i, c);
      if (inner(n.left) && inner(n.right) && r != l + 1)
        p.add("node {}: its inner children {} and {} are not side by side", i, l, r);
    }
    if (node_seen[i]) continue;
    const bool padding = i % 2 == 0 && i >= 2 && node_seen[i - 1] && n.left.ref == SGB_BVH_INVALID &&
                         n.right.ref == SGB_BVH_INVALID;
    if (!padding) p.add("node {} is not reachable from the root", i);
  }
  for (size_t i = 0; i < bvh.triangles.size(); ++i)
    if (!slot_seen[i]) p.add("triangle slot {} is in no leaf", i);
  for (size_t id = 0; id < triangles.size(); ++id) {
    const std::vector<Box>& boxes = leaf_boxes[id];
    if (boxes.empty()) {
      p.add("scene triangle {} is in no leaf", id);
      continue;
    }
    if (!splits && boxes.size() != 1) p.add("scene triangle {} is in {} leaves without spatial splits", id, boxes.size());
    // With spatial splits each leaf covers a piece of the triangle; every point of the triangle
    // must be in one of them.
    const glm::uvec3 t = triangles[id];
    for (const glm::vec3& s : triangle_samples(positions[t.x], positions[t.y], positions[t.z]))
      if (std::none_of(boxes.begin(), boxes.end(), [&](const Box& b) { return b.contains(s); }))
        p.add("point {} of scene triangle {} is in none of the {} leaf boxes that reference it", str(s), id, boxes.size());
  }

  // The stats say what the tree holds.
  const BvhStats& st = bvh.stats;
  if (st.node_count != bvh.nodes.size()) p.add("stats.node_count {} != {} nodes", st.node_count, bvh.nodes.size());
  if (options.triangle_pairs) {
    uint32_t real = 0;
    for (size_t i = 0; i < bvh.triangles.size(); ++i) real += scene_id(bvh.triangles[i]) != SGB_BVH_INVALID;
    if (st.triangle_references != real)
      p.add("stats.triangle_references {} != {} triangles (not fillers) in the buffer", st.triangle_references, real);
    if (st.pair_references * 2 != bvh.triangles.size())
      p.add("stats.pair_references {} != {} pair slots in the buffer", st.pair_references, bvh.triangles.size() / 2);
    if (!bvh.triangle_pairs) p.add("the BVH does not say it holds pairs");
  } else if (st.triangle_references != bvh.triangles.size()) {
    p.add("stats.triangle_references {} != {} triangles in the buffer", st.triangle_references, bvh.triangles.size());
  }
  if (st.leaf_count != shape.leaves) p.add("stats.leaf_count {} != {} leaves in the tree", st.leaf_count, shape.leaves);
  if (st.max_depth != shape.max_depth) p.add("stats.max_depth {} != {} measured", st.max_depth, shape.max_depth);
  if (!(st.sah_cost > 0.0 && std::isfinite(st.sah_cost)))
    p.add("stats.sah_cost {} is not positive and finite", st.sah_cost);
  if (!(st.build_ms >= 0.0 && std::isfinite(st.build_ms))) p.add("stats.build_ms {} is not a duration", st.build_ms);
  if (!triangles.empty() && st.sah_cost < options.traversal_cost)
    p.add("stats.sah_cost {} is below the root's own step ({})", st.sah_cost, options.traversal_cost);

  // The scene bounds and the grid.
  if (!triangles.empty()) {
    Box scene;
    for (const glm::uvec3& t : triangles)
      for (int k = 0; k < 3; ++k) {
        scene.lo = glm::min(scene.lo, positions[t[k]]);
        scene.hi = glm::max(scene.hi, positions[t[k]]);
      }
    if (bvh.bounds_min != scene.lo || bvh.bounds_max != scene.hi)
      p.add("bounds [{}, {}], the triangles span {}", str(bvh.bounds_min), str(bvh.bounds_max), scene.describe());
    if (glm::vec3(bvh.header.origin) != scene.lo)
      p.add("grid origin {} is not the scene's minimum {}", str(glm::vec3(bvh.header.origin)), str(scene.lo));
  }
  for (int a = 0; a < 3; ++a)
    if (!(bvh.header.scale[a] > 0.0f && std::isfinite(bvh.header.scale[a])))
      p.add("grid step {} on axis {} is not positive and finite", bvh.header.scale[a], a);
  if (bvh.header.origin.w != 0.0f || bvh.header.scale.w != 0.0f) p.add("the header's w components are not zero");

  // The texel buffer is the header, then the nodes, byte for byte.
  const std::vector<uint32_t> texels = bvh_node_texels(bvh);
  if (texels.size() != 8 + 8 * bvh.nodes.size())
    p.add("bvh_node_texels: {} words, expected {}", texels.size(), 8 + 8 * bvh.nodes.size());
  else if (std::memcmp(texels.data(), &bvh.header, 32) != 0 ||
           std::memcmp(texels.data() + 8, bvh.nodes.data(), bvh.nodes.size() * sizeof(gpu::BvhNode)) != 0)
    p.add("bvh_node_texels: the words differ from the header and nodes");

  if (shape_out) *shape_out = shape;
  return p;
}

void build_and_check(std::span<const glm::vec3> positions, std::span<const glm::uvec3> triangles,
                     const BvhBuildOptions& options, const char* what) {
  SCOPED_TRACE(fmt::format("{}, quality {}, leaves of up to {}", what, int(options.quality), options.max_leaf_size));
  const Bvh bvh = build_bvh(positions, triangles, options);
  TreeShape shape;
  const Problems p = check_bvh(bvh, positions, triangles, options, &shape);
  EXPECT_EQ(p.count, 0u) << p.describe();
  // The leaf entries: triangles, or pairs (as many as pair_triangles made).
  const size_t entries = options.triangle_pairs ? pair_triangles(positions, triangles).vertices.size() : triangles.size();
  const size_t references = options.triangle_pairs ? bvh.stats.pair_references : bvh.triangles.size();
  if (options.quality == BvhQuality::High) {
    EXPECT_GE(references, entries);
    EXPECT_LE(double(references), double(entries) * options.split_capacity + 0.5);
  } else {
    EXPECT_EQ(references, entries);
    EXPECT_EQ(bvh.stats.triangle_references, triangles.size());
  }
  std::cout << fmt::format("  {} (quality {}, leaf <= {}): {} triangles, {} nodes, {} leaves, {} references, depth {}, "
                           "SAH cost {:.2f}, {:.1f} ms\n",
                           what, int(options.quality), options.max_leaf_size, triangles.size(), bvh.stats.node_count,
                           bvh.stats.leaf_count, bvh.stats.triangle_references, bvh.stats.max_depth, bvh.stats.sah_cost,
                           bvh.stats.build_ms);
}

const Scene& paper_scene() {
  static const Scene scene = load_gltf(std::string(SGB_SCENES_DIR) + "/paper_scene.glb");
  return scene;
}

BvhBuildOptions options(BvhQuality quality, uint32_t max_leaf = 4, bool pairs = false) {
  BvhBuildOptions o;
  o.quality = quality;
  o.max_leaf_size = max_leaf;
  o.triangle_pairs = pairs;
  return o;
}

// ---- Real scenes -------------------------------------------------------------------------------

TEST(BvhBuild, PaperSceneHighQualityCoversEveryTriangle) {
  const Scene& s = paper_scene();
  ASSERT_GT(s.triangles.size(), 1000u);
  build_and_check(s.positions, s.triangles, options(BvhQuality::High), "paper scene");
}

TEST(BvhBuild, PaperSceneMediumQualityLeafBoxesHoldWholeTriangles) {
  const Scene& s = paper_scene();
  build_and_check(s.positions, s.triangles, options(BvhQuality::Medium), "paper scene");
}

TEST(BvhBuild, PaperSceneTrianglePairsCoverEveryTriangle) {
  const Scene& s = paper_scene();
  for (BvhQuality q : {BvhQuality::Medium, BvhQuality::High})
    build_and_check(s.positions, s.triangles, options(q, 2, true), "paper scene, triangle pairs");
}

TEST(BvhBuild, PaperSceneLowQuality) {
  const Scene& s = paper_scene();
  build_and_check(s.positions, s.triangles, options(BvhQuality::Low), "paper scene");
}

TEST(BvhBuild, ProceduralSceneAllQualitiesAndLeafSizes) {
  const raysets::TriangleSoup s = raysets::procedural_scene();
  for (BvhQuality q : {BvhQuality::Low, BvhQuality::Medium, BvhQuality::High})
    for (uint32_t leaf : {1u, 4u, SGB_BVH_MAX_LEAF})
      for (bool pairs : {false, true})
        build_and_check(s.positions, s.triangles, options(q, leaf, pairs),
                        pairs ? "procedural scene, triangle pairs" : "procedural scene");
}

TEST(BvhBuild, LeafSizeAboveTheLayoutsLimitIsClamped) {
  const raysets::TriangleSoup s = raysets::procedural_scene(16);
  BvhBuildOptions o = options(BvhQuality::Medium, 64);
  const Bvh bvh = build_bvh(s.positions, s.triangles, o);
  o.max_leaf_size = SGB_BVH_MAX_LEAF;  // what the checker must hold the tree to
  const Problems p = check_bvh(bvh, s.positions, s.triangles, o);
  EXPECT_EQ(p.count, 0u) << p.describe();
}

// The checker above is only worth something if it fails on broken trees: each of these
// corruptions of a good tree must be reported.
TEST(BvhBuild, CheckerReportsBrokenTrees) {
  const raysets::TriangleSoup s = raysets::procedural_scene(16);
  for (BvhQuality q : {BvhQuality::Medium, BvhQuality::High}) {
    const BvhBuildOptions o = options(q);
    const Bvh good = build_bvh(s.positions, s.triangles, o);
    ASSERT_EQ(check_bvh(good, s.positions, s.triangles, o).count, 0u);
    // The first leaf child in the node array, and an inner one.
    auto find = [](Bvh& b, bool leaf) -> gpu::BvhChild* {
      for (gpu::BvhNode& n : b.nodes)
        for (gpu::BvhChild* c : {&n.left, &n.right})
          if (c->ref != SGB_BVH_INVALID && ((c->ref >> SGB_BVH_COUNT_SHIFT) > 0) == leaf &&
              (!leaf || (c->ref >> SGB_BVH_COUNT_SHIFT) >= 2))
            return c;
      return nullptr;
    };
    struct Corruption {
      const char* what;
      void (*apply)(Bvh&, gpu::BvhChild* leaf, gpu::BvhChild* inner);
    };
    const Corruption corruptions[] = {
        {"a leaf box collapsed onto its low corner",
         [](Bvh&, gpu::BvhChild* l, gpu::BvhChild*) {
           l->lo_z_hi_x = (l->lo_z_hi_x & 0xFFFFu) | (l->lo_xy & 0xFFFFu) << 16;
           l->hi_yz = (l->lo_xy >> 16) | (l->lo_z_hi_x & 0xFFFFu) << 16;
         }},
        {"an inner box collapsed onto its low corner",
         [](Bvh&, gpu::BvhChild*, gpu::BvhChild* i) {
           i->lo_z_hi_x = (i->lo_z_hi_x & 0xFFFFu) | (i->lo_xy & 0xFFFFu) << 16;
           i->hi_yz = (i->lo_xy >> 16) | (i->lo_z_hi_x & 0xFFFFu) << 16;
         }},
        {"a leaf one triangle shorter",
         [](Bvh&, gpu::BvhChild* l, gpu::BvhChild*) { l->ref -= 1u << SGB_BVH_COUNT_SHIFT; }},
        {"a leaf turned into a node reference",
         [](Bvh&, gpu::BvhChild* l, gpu::BvhChild*) { l->ref &= SGB_BVH_INDEX_MASK; }},
        {"an inner child emptied", [](Bvh&, gpu::BvhChild*, gpu::BvhChild* i) { i->ref = SGB_BVH_INVALID; }},
        {"an inner child pointing past the nodes",
         [](Bvh& b, gpu::BvhChild*, gpu::BvhChild* i) { i->ref = uint32_t(b.nodes.size()); }},
        {"a triangle's id changed",
         [](Bvh& b, gpu::BvhChild* l, gpu::BvhChild*) {
           gpu::BvhTriangle& t = b.triangles[l->ref & SGB_BVH_INDEX_MASK];
           t.v0.w = std::bit_cast<float>(scene_id(t) ^ 1u);
         }},
        {"a vertex moved",
         [](Bvh& b, gpu::BvhChild* l, gpu::BvhChild*) { b.triangles[l->ref & SGB_BVH_INDEX_MASK].v1.x += 1e-3f; }},
        {"stats.max_depth off by one", [](Bvh& b, gpu::BvhChild*, gpu::BvhChild*) { b.stats.max_depth += 1; }},
        {"stats.leaf_count off by one", [](Bvh& b, gpu::BvhChild*, gpu::BvhChild*) { b.stats.leaf_count += 1; }},
        {"the grid origin moved by 2.5 steps",
         [](Bvh& b, gpu::BvhChild*, gpu::BvhChild*) { b.header.origin.x += b.header.scale.x * 2.5f; }},
    };
    for (const Corruption& c : corruptions) {
      SCOPED_TRACE(fmt::format("quality {}: {}", int(q), c.what));
      Bvh bad = good;
      gpu::BvhChild *leaf = find(bad, true), *inner = find(bad, false);
      ASSERT_TRUE(leaf && inner);
      c.apply(bad, leaf, inner);
      EXPECT_GT(check_bvh(bad, s.positions, s.triangles, o).count, 0u);
    }
  }
}

// The pair checks of check_bvh fail on broken pairs.
TEST(BvhBuild, CheckerReportsBrokenPairs) {
  const raysets::TriangleSoup s = raysets::procedural_scene(16);
  const BvhBuildOptions o = options(BvhQuality::Medium, 2, true);
  const Bvh good = build_bvh(s.positions, s.triangles, o);
  ASSERT_EQ(check_bvh(good, s.positions, s.triangles, o).count, 0u);
  size_t paired = SIZE_MAX, lone = SIZE_MAX;
  for (size_t i = 1; i < good.triangles.size(); i += 2)
    (scene_id(good.triangles[i]) == SGB_BVH_INVALID ? lone : paired) = i;
  ASSERT_NE(paired, SIZE_MAX);
  ASSERT_NE(lone, SIZE_MAX);
  const std::pair<const char*, std::function<void(Bvh&)>> corruptions[] = {
      {"a pair's d moved", [&](Bvh& b) { b.triangles[paired].v2.y += 1e-3f; }},
      {"a pair's second triangle starting elsewhere", [&](Bvh& b) { b.triangles[paired].v0 = b.triangles[paired - 1].v1; }},
      {"a filler with d != c", [&](Bvh& b) { b.triangles[lone].v2.x += 1.0f; }},
      {"a filler given a real id", [&](Bvh& b) { b.triangles[lone].v0.w = std::bit_cast<float>(0u); }},
      {"the flag off", [&](Bvh& b) { b.triangle_pairs = false; }},
  };
  for (const auto& [what, apply] : corruptions) {
    SCOPED_TRACE(what);
    Bvh bad = good;
    apply(bad);
    EXPECT_GT(check_bvh(bad, s.positions, s.triangles, o).count, 0u);
  }
}

// ---- Adversarial soups -------------------------------------------------------------------------

TEST(BvhBuild, CoincidentAndDegenerateTriangles) {
  // 1000 copies of one triangle (no split separates them), 200 zero-area triangles (all three
  // vertices the same point, and collinear ones) and a few ordinary ones.
  std::vector<glm::vec3> pos = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0.5f, 0.5f, 0.5f}, {2, 2, 2}, {3, 3, 3}, {4, 4, 4}};
  std::vector<glm::uvec3> tris;
  for (int i = 0; i < 1000; ++i) tris.push_back({0, 1, 2});
  for (int i = 0; i < 100; ++i) tris.push_back({3, 3, 3});
  for (int i = 0; i < 100; ++i) tris.push_back({4, 5, 6});
  tris.push_back({0, 4, 2});
  tris.push_back({1, 6, 3});
  for (BvhQuality q : {BvhQuality::Medium, BvhQuality::High})
    for (bool pairs : {false, true}) build_and_check(pos, tris, options(q, 4, pairs), "coincident soup");
}

TEST(BvhBuild, FlatSceneWithAZeroExtentAxis) {
  // A floor grid only: the scene's extent along y is zero, the grid step there must stay usable.
  std::vector<glm::vec3> pos;
  std::vector<glm::uvec3> tris;
  const uint32_t n = 40;
  for (uint32_t z = 0; z <= n; ++z)
    for (uint32_t x = 0; x <= n; ++x) pos.push_back({float(x) * 0.1f - 2.0f, 0.25f, float(z) * 0.07f + 1.0f});
  for (uint32_t z = 0; z < n; ++z)
    for (uint32_t x = 0; x < n; ++x) {
      const uint32_t a = z * (n + 1) + x;
      tris.push_back({a, a + n + 1, a + n + 2});
      tris.push_back({a, a + n + 2, a + 1});
    }
  for (BvhQuality q : {BvhQuality::Medium, BvhQuality::High})
    for (bool pairs : {false, true}) build_and_check(pos, tris, options(q, 4, pairs), "flat grid");
}

TEST(BvhBuild, RandomSoupsOfEveryFewTriangleCount) {
  // 1 to 40 triangles: the counts where the root may be a leaf, or one split away from one.
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (uint32_t count = 1; count <= 40; ++count) {
    std::vector<glm::vec3> pos;
    std::vector<glm::uvec3> tris;
    for (uint32_t i = 0; i < count; ++i) {
      const glm::vec3 c(u(rng) * 3.0f, u(rng) * 3.0f, u(rng) * 3.0f);
      for (int k = 0; k < 3; ++k) pos.push_back(c + glm::vec3(u(rng), u(rng), u(rng)));
      tris.push_back({3 * i, 3 * i + 1, 3 * i + 2});
    }
    for (int variant = 0; variant < 4; ++variant) {
      const BvhQuality q = variant % 2 ? BvhQuality::High : BvhQuality::Medium;
      SCOPED_TRACE(fmt::format("{} random triangles, {}", count, variant >= 2 ? "pairs" : "triangles"));
      const BvhBuildOptions o = options(q, 4, variant >= 2);
      const Bvh bvh = build_bvh(pos, tris, o);
      const Problems p = check_bvh(bvh, pos, tris, o);
      EXPECT_EQ(p.count, 0u) << p.describe();
    }
  }
}

// ---- Edge cases --------------------------------------------------------------------------------

TEST(BvhBuild, EmptySceneGivesARootWithTwoEmptyChildren) {
  for (size_t position_count : {0u, 3u}) {
    SCOPED_TRACE(fmt::format("{} positions, no triangles", position_count));
    const std::vector<glm::vec3> pos(position_count, glm::vec3(1.0f));
    const Bvh bvh = build_bvh(pos, std::span<const glm::uvec3>{});
    ASSERT_EQ(bvh.nodes.size(), 1u);
    EXPECT_EQ(bvh.nodes[0].left.ref, SGB_BVH_INVALID);
    EXPECT_EQ(bvh.nodes[0].right.ref, SGB_BVH_INVALID);
    EXPECT_TRUE(bvh.triangles.empty());
    EXPECT_EQ(bvh.stats.node_count, 1u);
    EXPECT_EQ(bvh.stats.leaf_count, 0u);
    EXPECT_EQ(bvh.stats.triangle_references, 0u);
    EXPECT_LE(bvh.stats.max_depth, 1u);
    // The grid is still well defined (the shaders decode the empty children's boxes too).
    for (int a = 0; a < 3; ++a) {
      EXPECT_TRUE(std::isfinite(bvh.header.origin[a]));
      EXPECT_GT(bvh.header.scale[a], 0.0f);
    }
    EXPECT_EQ(bvh_node_texels(bvh).size(), 16u);
  }
}

TEST(BvhBuild, SingleTriangleIsALeafUnderTheRoot) {
  const std::vector<glm::vec3> pos = {{1.0f, 2.0f, 3.0f}, {1.5f, 2.0f, 3.0f}, {1.0f, 2.5f, 3.25f}};
  const std::vector<glm::uvec3> tris = {{0, 1, 2}};
  for (BvhQuality q : {BvhQuality::Low, BvhQuality::Medium, BvhQuality::High}) {
    SCOPED_TRACE(fmt::format("quality {}", int(q)));
    const BvhBuildOptions o = options(q);
    const Bvh bvh = build_bvh(pos, tris, o);
    ASSERT_EQ(bvh.nodes.size(), 1u);
    const gpu::BvhNode& root = bvh.nodes[0];
    EXPECT_EQ(root.left.ref, 0u | 1u << SGB_BVH_COUNT_SHIFT) << "left: the leaf, first triangle 0, count 1";
    EXPECT_EQ(root.right.ref, SGB_BVH_INVALID);
    ASSERT_EQ(bvh.triangles.size(), 1u);
    EXPECT_EQ(scene_id(bvh.triangles[0]), 0u);
    const Box box = decode_smallest(bvh, root.left);
    for (const glm::vec3& v : pos) EXPECT_TRUE(box.contains(v)) << str(v) << " outside " << box.describe();
    EXPECT_EQ(bvh.stats.leaf_count, 1u);
    EXPECT_EQ(bvh.stats.max_depth, 2u);
    const Problems p = check_bvh(bvh, pos, tris, o);
    EXPECT_EQ(p.count, 0u) << p.describe();
  }
}


TEST(BvhBuild, NonFinitePositionsAreInputErrorsNamingThePosition) {
  const std::vector<glm::uvec3> tris = {{0, 1, 2}, {1, 2, 3}};
  const float bad_values[] = {kNaN, kInf, -kInf};
  for (int axis = 0; axis < 3; ++axis)
    for (float bad : bad_values) {
      std::vector<glm::vec3> pos = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}};
      pos[2][axis] = bad;
      SCOPED_TRACE(fmt::format("position 2 axis {} = {}", axis, bad));
      const std::string msg = thrown_message<InputError>([&] { build_bvh(pos, tris); });
      EXPECT_CONTAINS(msg, "position 2");
      EXPECT_CONTAINS(msg, "not finite");
    }
}

TEST(BvhBuild, OutOfRangeIndicesAreInputErrorsNamingTheTriangle) {
  const std::vector<glm::vec3> pos = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}};
  for (int k = 0; k < 3; ++k) {
    std::vector<glm::uvec3> tris = {{0, 1, 2}, {1, 2, 3}, {0, 2, 3}};
    tris[1][k] = 4;  // one past the end
    SCOPED_TRACE(fmt::format("triangle 1 index {} = 4", k));
    const std::string msg = thrown_message<InputError>([&] { build_bvh(pos, tris); });
    EXPECT_CONTAINS(msg, "triangle 1");
    EXPECT_CONTAINS(msg, "vertex 4");
    EXPECT_CONTAINS(msg, "4 positions");
  }
  const std::vector<glm::uvec3> huge = {{0, 1, 0xFFFFFFFFu}};
  EXPECT_CONTAINS(thrown_message<InputError>([&] { build_bvh(pos, huge); }), "triangle 0");
}

// ---- Quantization ------------------------------------------------------------------------------

// ---- Origin paths (bvh_origin_path_texels, read by lib/bvh.glsl's sgb_bvh_start_on_path) -------

// Every leaf reachable from `ref` (an inner node or a leaf child ref).
void collect_leaves(const Bvh& bvh, uint32_t ref, std::vector<uint32_t>& leaves) {
  if (ref == SGB_BVH_INVALID) return;
  if ((ref >> SGB_BVH_COUNT_SHIFT) != 0u) {
    leaves.push_back(ref);
    return;
  }
  collect_leaves(bvh, bvh.nodes[ref].left.ref, leaves);
  collect_leaves(bvh, bvh.nodes[ref].right.ref, leaves);
}

// For origins on the paper scene's vertices, inside its bounds and outside them: each origin's
// head names its records, the records are the siblings met on a way down through boxes that hold
// the origin (decoded as the shaders decode them), the way stops where no child holds it, and the
// records with the deepest node cover every leaf of the tree exactly once. A traversal that starts
// from the path (pushing the siblings the ray hits) therefore misses no triangle.
TEST(BvhOriginPaths, SiblingsAndTheDeepestNodeCoverTheTreeOnce) {
  const Scene& s = paper_scene();
  const Bvh bvh = build_bvh(s.positions, s.triangles);
  std::vector<glm::vec3> origins;
  for (size_t v = 0; v < s.positions.size(); v += 97) origins.push_back(s.positions[v] + 1e-4f * s.normals[v]);
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-0.2f, 1.2f);  // some outside the bounds
  for (int k = 0; k < 200; ++k)
    origins.push_back(bvh.bounds_min + glm::vec3(u(rng), u(rng), u(rng)) * (bvh.bounds_max - bvh.bounds_min));
  const std::vector<gpu::BvhChild> texels = bvh_origin_path_texels(bvh, origins);
  ASSERT_GE(texels.size(), origins.size());
  std::vector<uint32_t> all;
  collect_leaves(bvh, 0u, all);
  std::sort(all.begin(), all.end());
  const glm::vec3 grid_origin(bvh.header.origin), grid_scale(bvh.header.scale);
  uint64_t levels = 0;
  for (size_t o = 0; o < origins.size(); ++o) {
    const gpu::BvhChild head = texels[o];
    ASSERT_LE(uint64_t(head.lo_xy) + head.lo_z_hi_x, texels.size()) << "origin " << o;
    ASSERT_GE(head.lo_xy, origins.size()) << "records follow the heads";
    const glm::vec3 p = (origins[o] - grid_origin) / grid_scale;
    const auto holds = [&](const gpu::BvhChild& c) {
      glm::vec3 lo, hi;
      bvh_child_bounds(bvh.header, c, lo, hi);
      const glm::vec3 qlo = (lo - grid_origin) / grid_scale, qhi = (hi - grid_origin) / grid_scale;
      return c.ref != SGB_BVH_INVALID && glm::all(glm::greaterThanEqual(p, glm::round(qlo))) &&
             glm::all(glm::lessThanEqual(p, glm::round(qhi)));
    };
    // Walk down again: at each node the child that holds the origin (the left when both do) is
    // taken and the other, unless empty, must be the next record.
    uint32_t cur = 0, next = head.lo_xy;
    while (cur != SGB_BVH_INVALID && (cur >> SGB_BVH_COUNT_SHIFT) == 0u) {
      const gpu::BvhNode& node = bvh.nodes[cur];
      const bool in_left = holds(node.left), in_right = holds(node.right);
      if (!in_left && !in_right) break;
      const gpu::BvhChild& other = in_left ? node.right : node.left;
      if (other.ref != SGB_BVH_INVALID) {
        ASSERT_LT(next, head.lo_xy + head.lo_z_hi_x) << "origin " << o << ": a sibling is missing";
        EXPECT_EQ(std::memcmp(&texels[next], &other, sizeof(other)), 0) << "origin " << o << ", record " << next;
        ++next;
      }
      cur = in_left ? node.left.ref : node.right.ref;
    }
    EXPECT_EQ(next, head.lo_xy + head.lo_z_hi_x) << "origin " << o << ": extra records";
    EXPECT_EQ(head.hi_yz, cur) << "origin " << o;
    levels += head.lo_z_hi_x;
    std::vector<uint32_t> covered;
    collect_leaves(bvh, head.hi_yz, covered);
    for (uint32_t r = head.lo_xy; r < head.lo_xy + head.lo_z_hi_x; ++r) {
      ASSERT_NE(texels[r].ref, SGB_BVH_INVALID) << "empty siblings are left out";
      collect_leaves(bvh, texels[r].ref, covered);
    }
    std::sort(covered.begin(), covered.end());
    ASSERT_EQ(covered, all) << "origin " << o << ": the path and its siblings must cover every leaf once";
  }
  std::cout << fmt::format("  origin paths: {} origins, {:.1f} siblings each on average\n", origins.size(),
                           double(levels) / double(origins.size()));
  EXPECT_GT(levels, 5 * origins.size()) << "origins inside the scene sit deep in the tree";
}

float ulp(float v) {
  const float a = std::fabs(v);
  return std::nextafter(a, kInf) - a;
}

// Random boxes (one triangle spanning each, one triangle per leaf, so each leaf's box is exactly
// one known box) in a scene whose grid origin is far from zero, (1000, -500, 2): the decoded boxes,
// with or without FMA, must hold their triangles, and stay within a few grid steps of them (a grid
// that always answered the scene's bounds would never shrink either). Two hazards: a grid step
// below the float spacing of the coordinates (extent 1 at x = 1000), and coordinates near zero on
// a grid that starts at y = -500, where origin + q * scale rounds to the spacing of 500, far
// coarser than that of the coordinate itself (the last case: a quantizer without its outward step
// fails there).
TEST(BvhQuantization, DecodedBoxesNeverShrinkAtALargeOffset) {
  const glm::vec3 offset(1000.0f, -500.0f, 2.0f);
  struct Case {
    glm::vec3 extent;                // the scene: [offset, offset + extent]
    glm::vec3 cluster_lo, cluster_hi;  // where the boxes are
  };
  const Case cases[] = {
      {glm::vec3(1.0f), offset, offset + glm::vec3(1.0f)},
      {glm::vec3(37.0f), offset, offset + glm::vec3(37.0f)},
      {glm::vec3(4000.0f), offset, offset + glm::vec3(4000.0f)},
      {glm::vec3(3.0f, 501.0f, 3.0f), glm::vec3(1000.0f, -0.5f, 2.0f), glm::vec3(1003.0f, 0.5f, 5.0f)},
  };
  for (const Case& cs : cases) {
    SCOPED_TRACE(fmt::format("scene [{}, {}], boxes in [{}, {}]", str(offset), str(offset + cs.extent), str(cs.cluster_lo),
                             str(cs.cluster_hi)));
    std::mt19937 rng(uint32_t(cs.extent.y * 10.0f + cs.cluster_lo.y));
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    // The first triangle spans the whole scene (it fixes the grid); the others are random boxes,
    // sizes from the float spacing up to the cluster's size.
    std::vector<glm::vec3> pos = {offset, offset + cs.extent, glm::vec3(offset.x, offset.y + cs.extent.y, offset.z)};
    std::vector<glm::uvec3> tris = {{0, 1, 2}};
    const glm::vec3 cluster = cs.cluster_hi - cs.cluster_lo;
    for (uint32_t i = 1; i < 4000; ++i) {
      const float size = std::pow(10.0f, -6.0f * u(rng));
      glm::vec3 lo, hi;
      for (int a = 0; a < 3; ++a) {
        lo[a] = cs.cluster_lo[a] + u(rng) * cluster[a];
        hi[a] = std::min(lo[a] + size * cluster[a] * u(rng), cs.cluster_hi[a]);
      }
      // v0 = lo, v1 = hi, v2 between: the triangle's bounding box is exactly [lo, hi].
      pos.push_back(lo);
      pos.push_back(hi);
      pos.push_back(glm::vec3(lo.x, hi.y, 0.5f * (lo.z + hi.z)));
      tris.push_back({3 * i, 3 * i + 1, 3 * i + 2});
    }
    const BvhBuildOptions o = options(BvhQuality::Medium, 1);
    const Bvh bvh = build_bvh(pos, tris, o);
    const Problems tree = check_bvh(bvh, pos, tris, o);
    EXPECT_EQ(tree.count, 0u) << tree.describe();

    Problems p;
    for (const gpu::BvhNode& n : bvh.nodes)
      for (const gpu::BvhChild* c : {&n.left, &n.right}) {
        if (c->ref == SGB_BVH_INVALID || (c->ref >> SGB_BVH_COUNT_SHIFT) == 0) continue;
        const uint32_t id = scene_id(bvh.triangles[c->ref & SGB_BVH_INDEX_MASK]);
        const glm::vec3 lo = pos[3 * id], hi = pos[3 * id + 1];
        const Box small = decode_smallest(bvh, *c), plain = decode(bvh, *c);
        for (int a = 0; a < 3; ++a) {
          if (small.lo[a] > lo[a] || small.hi[a] < hi[a])
            p.add("triangle {} axis {}: [{:.9g}, {:.9g}] decodes to [{:.9g}, {:.9g}] (with or without FMA)", id, a, lo[a],
                  hi[a], small.lo[a], small.hi[a]);
          const float s = bvh.header.scale[a];
          const float slack_lo = lo[a] - plain.lo[a], slack_hi = plain.hi[a] - hi[a];
          if (slack_lo > 3.0f * s + 2.0f * ulp(lo[a]) || slack_hi > 3.0f * s + 2.0f * ulp(hi[a]))
            p.add("triangle {} axis {}: [{:.9g}, {:.9g}] decodes to [{:.9g}, {:.9g}], looser than 3 grid steps of {:.3g}",
                  id, a, lo[a], hi[a], plain.lo[a], plain.hi[a], s);
        }
      }
    EXPECT_EQ(p.count, 0u) << p.describe();
  }
}

// ---- Triangle pairs ------------------------------------------------------------------------------

// What pair_triangles must give: every scene triangle once; (a, b, c) a rotation of the first
// triangle's own indices with the shared edge (c, a); (a, c, d) the second's vertices (by
// position); a lone triangle as (a, b, c, c) with the id SGB_BVH_INVALID.
Problems check_pairs(const TrianglePairs& pairs, std::span<const glm::vec3> positions, std::span<const glm::uvec3> triangles) {
  Problems p;
  if (pairs.vertices.size() != pairs.ids.size()) p.add("{} vertex entries, {} id entries", pairs.vertices.size(), pairs.ids.size());
  std::vector<int> seen(triangles.size(), 0);
  const auto same_set = [&](std::array<uint32_t, 3> x, glm::uvec3 t) {
    std::array<glm::vec3, 3> a = {positions[x[0]], positions[x[1]], positions[x[2]]};
    std::array<glm::vec3, 3> b = {positions[t.x], positions[t.y], positions[t.z]};
    const auto less = [](const glm::vec3& u, const glm::vec3& v) {
      return u.x != v.x ? u.x < v.x : (u.y != v.y ? u.y < v.y : u.z < v.z);
    };
    std::sort(a.begin(), a.end(), less);
    std::sort(b.begin(), b.end(), less);
    return a == b;
  };
  for (size_t i = 0; i < std::min(pairs.vertices.size(), pairs.ids.size()); ++i) {
    const glm::uvec4 q = pairs.vertices[i];
    const glm::uvec2 id = pairs.ids[i];
    if (id.x >= triangles.size()) {
      p.add("pair {}: first id {} past the {} triangles", i, id.x, triangles.size());
      continue;
    }
    ++seen[id.x];
    const glm::uvec3 t = triangles[id.x];
    const bool rotation = (q.x == t.y && q.y == t.z && q.z == t.x) || (q.x == t.z && q.y == t.x && q.z == t.y) ||
                          (q.x == t.x && q.y == t.y && q.z == t.z);
    if (!rotation) p.add("pair {}: ({}, {}, {}) is not a rotation of triangle {}'s indices", i, q.x, q.y, q.z, id.x);
    if (id.y == SGB_BVH_INVALID) {
      if (q.w != q.z) p.add("pair {}: a lone triangle with d = {} != c = {}", i, q.w, q.z);
      continue;
    }
    if (id.y >= triangles.size() || id.y == id.x) {
      p.add("pair {}: second id {} (first {})", i, id.y, id.x);
      continue;
    }
    ++seen[id.y];
    if (!same_set({q.x, q.z, q.w}, triangles[id.y]))
      p.add("pair {}: (a, c, d) = ({}, {}, {}) is not triangle {}'s vertices", i, q.x, q.z, q.w, id.y);
  }
  for (size_t t = 0; t < triangles.size(); ++t)
    if (seen[t] != 1) p.add("triangle {} is in {} pairs", t, seen[t]);
  return p;
}

TEST(TrianglePairs, AGridPairsEveryTriangleAcrossAnEdge) {
  std::vector<glm::vec3> pos;
  std::vector<glm::uvec3> tris;
  const uint32_t n = 12;
  for (uint32_t z = 0; z <= n; ++z)
    for (uint32_t x = 0; x <= n; ++x) pos.push_back({float(x), 0.0f, float(z) * 0.5f});
  for (uint32_t z = 0; z < n; ++z)
    for (uint32_t x = 0; x < n; ++x) {
      const uint32_t a = z * (n + 1) + x;
      tris.push_back({a, a + n + 1, a + n + 2});
      tris.push_back({a, a + n + 2, a + 1});
    }
  const TrianglePairs pairs = pair_triangles(pos, tris);
  const Problems p = check_pairs(pairs, pos, tris);
  EXPECT_EQ(p.count, 0u) << p.describe();
  EXPECT_EQ(pairs.vertices.size(), size_t(n) * n) << "each cell's two triangles make one pair";
}

TEST(TrianglePairs, SplitVerticesAtASeamStillPair) {
  // One quad whose two triangles share no index, only the positions of their diagonal.
  const std::vector<glm::vec3> pos = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  const std::vector<glm::uvec3> tris = {{0, 1, 2}, {3, 4, 5}};
  const TrianglePairs pairs = pair_triangles(pos, tris);
  EXPECT_EQ(check_pairs(pairs, pos, tris).count, 0u) << check_pairs(pairs, pos, tris).describe();
  ASSERT_EQ(pairs.vertices.size(), 1u);
  EXPECT_EQ(pos[pairs.vertices[0].w], glm::vec3(0, 1, 0)) << "d is the second triangle's corner off the diagonal";
}

TEST(TrianglePairs, FoldedDegenerateAndNonManifoldTrianglesStayAloneWhereTheyMust) {
  // Two triangles folded at a right angle along their edge (the pair's box would be a cube, more
  // than the two flat boxes together), a triangle with a repeated index on a real triangle's edge,
  // and three triangles on one edge (the flat two pair, the third stays alone).
  const std::vector<glm::vec3> pos = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1},  // 0-3: the fold
                                      {5, 0, 0}, {6, 0, 0}, {5.5f, 1, 0},              // 4-6
                                      {10, 0, 0}, {11, 0, 0}, {10.5f, 1, 0}, {10.5f, -1, 0}, {10.5f, 0, 0.01f}};
  const std::vector<glm::uvec3> tris = {{0, 1, 2}, {0, 2, 3}, {4, 5, 6}, {4, 5, 5}, {7, 8, 9}, {8, 7, 10}, {7, 8, 11}};
  const TrianglePairs pairs = pair_triangles(pos, tris);
  const Problems p = check_pairs(pairs, pos, tris);
  EXPECT_EQ(p.count, 0u) << p.describe();
  std::vector<glm::uvec2> made;
  for (const glm::uvec2& id : pairs.ids)
    if (id.y != SGB_BVH_INVALID) made.push_back(glm::uvec2(std::min(id.x, id.y), std::max(id.x, id.y)));
  ASSERT_EQ(made.size(), 1u) << "only the flat pair on the shared edge";
  EXPECT_EQ(made[0], glm::uvec2(4, 5));
  EXPECT_EQ(pairs.vertices.size(), 6u);
}

TEST(TrianglePairs, PaperSceneMostlyPairs) {
  const Scene& s = paper_scene();
  const TrianglePairs pairs = pair_triangles(s.positions, s.triangles);
  const Problems p = check_pairs(pairs, s.positions, s.triangles);
  EXPECT_EQ(p.count, 0u) << p.describe();
  const size_t paired = 2 * (s.triangles.size() - pairs.vertices.size());
  std::printf("paper scene: %zu triangles, %zu pairs (%.1f%% of the triangles paired)\n", s.triangles.size(),
              pairs.vertices.size(), 100.0 * double(paired) / double(s.triangles.size()));
  EXPECT_GT(paired, s.triangles.size() * 8 / 10) << "closed meshes pair almost every triangle";
}

// bvh_rotated_triangle_pairs: leaf entry i three times, rotation k with the components in the
// order (k + 1, k + 2, k) mod 3, packed a.xyz b.x | b.yz c.xy | c.z d.xyz.
TEST(BvhRotatedTrianglePairs, HoldEachPairsFourVerticesInTheThreeCyclicOrders) {
  const Scene& s = paper_scene();
  BvhBuildOptions o;
  o.triangle_pairs = true;
  o.max_leaf_size = 2;
  const Bvh bvh = build_bvh(s.positions, s.triangles, o);
  const std::vector<gpu::BvhTriangle> rotated = bvh_rotated_triangle_pairs(bvh);
  ASSERT_EQ(rotated.size(), 3 * bvh.triangles.size() / 2);
  for (size_t i = 0; i < bvh.triangles.size() / 2; ++i) {
    const gpu::BvhTriangle& first = bvh.triangles[2 * i];
    const glm::vec4 v[4] = {first.v0, first.v1, first.v2, bvh.triangles[2 * i + 1].v2};
    for (int k = 0; k < 3; ++k) {
      const gpu::BvhTriangle& r = rotated[3 * i + size_t(k)];
      const float words[12] = {r.v0.x, r.v0.y, r.v0.z, r.v0.w, r.v1.x, r.v1.y, r.v1.z, r.v1.w, r.v2.x, r.v2.y, r.v2.z, r.v2.w};
      for (int vertex = 0; vertex < 4; ++vertex)
        for (int c = 0; c < 3; ++c)
          ASSERT_EQ(words[3 * vertex + c], v[vertex][(k + 1 + c) % 3]) << "entry " << i << ", rotation " << k << ", vertex "
                                                                        << vertex << ", component " << c;
    }
  }
  EXPECT_THROW(bvh_rotated_triangle_pairs(build_bvh(s.positions, s.triangles)), Error);
}

// bvh_rotated_triangles: triangle i three times, rotation k with the components in the order
// (k + 1, k + 2, k) mod 3 (the watertight test's kx, ky, kz for a ray whose largest direction axis
// is k), the id in v0.w of each, and the order of the leaves kept.
TEST(BvhRotatedTriangles, HoldEachTriangleInTheThreeCyclicOrders) {
  const Scene& s = paper_scene();
  const Bvh bvh = build_bvh(s.positions, s.triangles);
  const std::vector<gpu::BvhTriangle> rotated = bvh_rotated_triangles(bvh);
  ASSERT_EQ(rotated.size(), 3 * bvh.triangles.size());
  for (size_t i = 0; i < bvh.triangles.size(); ++i) {
    const gpu::BvhTriangle& t = bvh.triangles[i];
    for (int k = 0; k < 3; ++k) {
      const gpu::BvhTriangle& r = rotated[3 * i + size_t(k)];
      const int kx = (k + 1) % 3, ky = (k + 2) % 3;
      const glm::vec4* from[3] = {&t.v0, &t.v1, &t.v2};
      const glm::vec4* to[3] = {&r.v0, &r.v1, &r.v2};
      for (int v = 0; v < 3; ++v) {
        ASSERT_EQ((*to[v]).x, (*from[v])[kx]) << "triangle " << i << ", rotation " << k << ", vertex " << v;
        ASSERT_EQ((*to[v]).y, (*from[v])[ky]) << "triangle " << i << ", rotation " << k << ", vertex " << v;
        ASSERT_EQ((*to[v]).z, (*from[v])[k]) << "triangle " << i << ", rotation " << k << ", vertex " << v;
      }
      ASSERT_EQ(std::bit_cast<uint32_t>(r.v0.w), std::bit_cast<uint32_t>(t.v0.w)) << "triangle " << i << ": the id";
    }
  }
}

}  // namespace
}  // namespace sgb
