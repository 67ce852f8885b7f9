// The compute BVH traversal (shaders/lib/bvh.glsl through the ray-cast pass) against Embree
// (rtcIntersect1, rtcOccluded1) on the same rays over the paper scene: coherent camera rays,
// incoherent ones and adversarial ones (axis-aligned, grazing, leaving a surface, aimed exactly at
// vertices and edges), more than 10^6 in all. Then any-hit queries, the ignored start triangle,
// and watertightness from inside the procedural scene's closed sphere.
//
// The thresholds are the issue's: hit/miss agreement >= 99.99% with every disagreement near a
// triangle edge, the same triangle on >= 99.99% of common hits, and a relative hit-distance error
// <= 1e-5 on the same triangle. Where float32 itself makes two correct tracers differ by more
// (measured and explained below: short and grazing hits, coplanar overlapping faces, edge-on
// triangles, rays aimed exactly at edges and vertices), the rays concerned are checked one by one
// against the exact geometry instead, and none may be left unexplained.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "frame/ray_caster.h"
#include "gpu_test_support.h"
#include "scene/bvh.h"
#include "scene/embree_scene.h"
#include "scene/manifest.h"
#include "scene/ray_compare.h"
#include "scene/ray_sets.h"
#include "scene/scene.h"

namespace sgb {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

std::string str(glm::vec3 v) { return fmt::format("({:.9g}, {:.9g}, {:.9g})", v.x, v.y, v.z); }

// ---- Adjudication against the exact geometry ---------------------------------------------------
//
// compare_hits counts a ray as a failure on the two tracers' answers alone. Measured on these sets,
// three of its counts are not errors of either tracer but of float32 itself, so each ray they name
// is looked at again here, against the exact geometry (double precision on the same float inputs),
// and only the rays that this cannot explain fail the test:
// - Hit distance: Woop's test and Embree's round differently, and the relative error of t in float is
//   not bounded by a constant: it grows with kappa = max(1, L / t) / cos(theta) (L: the farthest vertex
//   from the origin, theta: the angle to the normal), so a ray that starts on a surface and hits a
//   neighbour 10^-5 away, or one that grazes a plane, differs by far more than 1e-5 although both
//   tracers are within a few ulps of the exact value. Measured over all the sets: the compute error
//   is at most 13 eps kappa (Embree's 4.1), the median 0.1 to 0.4. A t off by more than 1e-5 from
//   Embree's is accepted when it is within max(1e-5, 32 eps kappa) of the exact distance.
// - Other triangle at the same distance: the paper scene has coplanar overlapping faces (267 of the
//   random rays, 218 of the axis-aligned ones, and all of them coplanar), and rays aimed at a shared
//   edge or vertex hit both sides at one distance. Accepted when the exact ray does hit the compute
//   triangle there, or passes within the boundary tolerance below of its boundary.
// - A hit on one side and a miss or a farther hit on the other: accepted when the ray passes within
//   1e-6 (relative to the distance and the coordinates, about 16 ulps) of the boundary of the nearer
//   triangle, the one the other tracer passed by. The barycentric edge distance compare_hits uses is
//   not enough for this: a triangle seen edge-on (the ray in its plane, det ~ 1e-9) has ill-
//   conditioned barycentrics, and two such rays of the edge-and-vertex set hit 1.5e-3 and 2e-3 from
//   an edge in barycentrics although they pass within one ulp of it in space. Measured: every such
//   disagreement on these sets passes within 6e-8 of the boundary.
// A compute hit in a disagreement must itself be genuine (the exact ray inside its triangle or
// within the tolerance of its boundary).
constexpr double kEps = 0x1p-24;
constexpr double kBoundaryTolerance = 1e-6;
constexpr double kTConditionFactor = 32.0;

struct ExactHit {
  double t = 0.0, b1 = 0.0, b2 = 0.0;  // barycentrics of v1 and v2
  bool parallel = true;
  double margin() const { return std::min({1.0 - b1 - b2, b1, b2}); }  // > 0: strictly inside
};

ExactHit exact_hit(glm::dvec3 o, glm::dvec3 d, glm::dvec3 a, glm::dvec3 b, glm::dvec3 c) {
  ExactHit h;
  const glm::dvec3 e1 = b - a, e2 = c - a, p = glm::cross(d, e2);
  const double det = glm::dot(e1, p);
  if (det == 0.0) return h;
  const glm::dvec3 s = o - a, q = glm::cross(s, e1);
  h.b1 = glm::dot(s, p) / det;
  h.b2 = glm::dot(d, q) / det;
  h.t = glm::dot(e2, q) / det;
  h.parallel = false;
  return h;
}

// Distance between the line o + s d and the segment [p, q].
double line_segment_distance(glm::dvec3 o, glm::dvec3 d, glm::dvec3 p, glm::dvec3 q) {
  const glm::dvec3 dn = glm::normalize(d), e = q - p, w = p - o;
  auto at = [&](double u) {
    const glm::dvec3 x = w + u * e;
    return glm::length(x - glm::dot(x, dn) * dn);
  };
  const glm::dvec3 e_perp = e - glm::dot(e, dn) * dn, w_perp = w - glm::dot(w, dn) * dn;
  const double ee = glm::dot(e_perp, e_perp);
  const double u = ee > 0.0 ? std::clamp(-glm::dot(w_perp, e_perp) / ee, 0.0, 1.0) : 0.0;
  return std::min({at(u), at(0.0), at(1.0)});
}

struct Adjudication {
  uint64_t t_conditioned = 0;           // same triangle, t off Embree's by > 1e-5, within the exact bound
  uint64_t verified_ties = 0;           // other triangle, same t, the compute triangle really is there
  uint64_t boundary_disagreements = 0;  // hit/miss or nearer/farther: the ray grazes the nearer one's boundary
  uint64_t unexplained = 0;
  double max_t_ratio = 0.0;       // |t - t_exact| / (eps kappa t_exact) over the t_conditioned rays
  double max_boundary_gap = 0.0;  // relative, over the boundary disagreements
  std::string examples;           // the first unexplained rays

  std::string describe() const {
    return fmt::format("adjudicated: {} t within 32 eps kappa (max {:.3g} eps kappa), {} verified ties, {} boundary "
                       "disagreements (max gap {:.3g}), {} unexplained",
                       t_conditioned, max_t_ratio, verified_ties, boundary_disagreements, max_boundary_gap, unexplained);
  }
};

std::string describe_hit(const gpu::RayHit& h) {
  if (h.triangle == SGB_BVH_INVALID) return "miss";
  return fmt::format("triangle {} t {:.9g} u {:.6g} v {:.6g}", h.triangle, h.t, h.u, h.v);
}

Adjudication adjudicate(std::span<const gpu::Ray> rays, std::span<const gpu::RayHit> reference,
                        std::span<const gpu::RayHit> tested, std::span<const glm::vec3> positions,
                        std::span<const glm::uvec3> triangles) {
  Adjudication a;
  for (size_t i = 0; i < rays.size(); ++i) {
    const gpu::RayHit &e = reference[i], &g = tested[i];
    const bool eh = e.triangle != SGB_BVH_INVALID, gh = g.triangle != SGB_BVH_INVALID;
    if (!eh && !gh) continue;
    const glm::dvec3 o(glm::vec3(rays[i].origin_tmin)), d(glm::vec3(rays[i].direction_tmax));
    const double d_len = glm::length(d);
    auto vertex = [&](uint32_t tri, int k) { return glm::dvec3(positions[triangles[tri][k]]); };
    auto exact = [&](uint32_t tri) { return exact_hit(o, d, vertex(tri, 0), vertex(tri, 1), vertex(tri, 2)); };
    // The ray's distance to the triangle's boundary, relative to the scale of the numbers involved.
    auto boundary_gap = [&](uint32_t tri, double t) {
      const glm::dvec3 v0 = vertex(tri, 0), v1 = vertex(tri, 1), v2 = vertex(tri, 2);
      const double gap = std::min({line_segment_distance(o, d, v0, v1), line_segment_distance(o, d, v1, v2),
                                   line_segment_distance(o, d, v2, v0)});
      return gap / std::max({t * d_len, std::fabs(o.x), std::fabs(o.y), std::fabs(o.z), 1e-3});
    };
    auto genuine = [&](uint32_t tri, double t) {
      return exact(tri).margin() >= 0.0 || boundary_gap(tri, t) <= kBoundaryTolerance;
    };
    std::string verdict;
    if (eh && gh && e.triangle == g.triangle) {
      if (std::fabs(double(g.t) - e.t) <= 1e-5 * std::fabs(e.t)) continue;
      const ExactHit x = exact(g.triangle);
      const glm::dvec3 v0 = vertex(g.triangle, 0), v1 = vertex(g.triangle, 1), v2 = vertex(g.triangle, 2);
      const double far = std::max({glm::length(v0 - o), glm::length(v1 - o), glm::length(v2 - o)});
      const double cos_theta = std::fabs(glm::dot(glm::normalize(glm::cross(v1 - v0, v2 - v0)), d / d_len));
      // A ray in the triangle's plane (or behind the origin in exact arithmetic): t is not defined
      // by the plane, any t along the overlap is right.
      if (x.parallel || !(x.t > 0.0) || cos_theta == 0.0) {
        ++a.t_conditioned;
        continue;
      }
      const double kappa = std::max(1.0, far / (x.t * d_len)) / cos_theta;
      const double err = std::fabs(double(g.t) - x.t) / x.t;
      a.max_t_ratio = std::max(a.max_t_ratio, err / (kEps * kappa));
      if (err <= 1e-5 || err <= kTConditionFactor * kEps * kappa) {
        ++a.t_conditioned;
        continue;
      }
      verdict = fmt::format("t {:.9g}, exact {:.9g}: {:.3g} eps kappa (kappa {:.3g})", g.t, x.t, err / (kEps * kappa),
                            kappa);
    } else if (eh && gh && std::fabs(double(g.t) - e.t) <= 1e-5 * std::fabs(e.t)) {
      if (genuine(g.triangle, g.t)) {
        ++a.verified_ties;
        continue;
      }
      verdict = "a tie on a triangle the exact ray does not hit";
    } else {
      const bool embree_nearer = eh && (!gh || e.t < g.t);
      const uint32_t nearer = embree_nearer ? e.triangle : g.triangle;
      const double gap = boundary_gap(nearer, embree_nearer ? e.t : g.t);
      if (gap <= kBoundaryTolerance && (!gh || genuine(g.triangle, g.t))) {
        ++a.boundary_disagreements;
        a.max_boundary_gap = std::max(a.max_boundary_gap, gap);
        continue;
      }
      verdict = fmt::format("the nearer triangle {} is {:.3g} (relative) from the ray at its boundary", nearer, gap);
    }
    if (a.unexplained++ < 8)
      a.examples += fmt::format("  ray {}: origin {} direction {} t_min {}\n    Embree:  {}\n    compute: {}\n    {}\n",
                                i,
                                str(glm::vec3(rays[i].origin_tmin)), str(glm::vec3(rays[i].direction_tmax)),
                                rays[i].origin_tmin.w, describe_hit(e), describe_hit(g), verdict);
  }
  return a;
}

// What a ray set is held to. The defaults are the thresholds.
struct Expect {
  double agreement = 0.9999;            // hit/miss
  double triangle_agreement = 0.9999;   // same triangle on common hits, verified ties aside
  bool barycentric_edge_checks = true;  // compare_hits' own far-from-edge and not-a-tie counts are 0
  bool raw_t_check = false;  // compare_hits' t_error_over is 0 as it stands (rays that start far from surfaces)
};

// The closest-hit ray sets against Embree: at least 10^6 rays in all (the count).
constexpr size_t kCameraSide = 512, kRandomRays = 262144, kAxisAlignedRays = 131072, kGrazingRays = 131072,
                 kHemisphereRays = 262144, kEdgeVertexRays = 131072;
constexpr size_t kClosestHitRays =
    kCameraSide * kCameraSide + kRandomRays + kAxisAlignedRays + kGrazingRays + kHemisphereRays + kEdgeVertexRays;
static_assert(kClosestHitRays >= 1000000);

// The paper scene, its BVH and its Embree twin, built once for the whole suite; each test makes
// its own RayCaster on its own validated context (GpuTest).
struct PaperScene {
  Scene scene;
  Bvh bvh;
  std::unique_ptr<EmbreeScene> embree;
  Camera camera;
};

class BvhTraversalTest : public test::GpuTest {
 protected:
  static void SetUpTestSuite() {
    std::cout << fmt::format("closest-hit rays against Embree over all the ray sets: {}\n", kClosestHitRays);
    shared_ = new PaperScene();
    shared_->scene = load_gltf(test::scene_file("paper_scene.glb"));
    shared_->bvh = build_bvh(shared_->scene.positions, shared_->scene.triangles);
    shared_->embree = std::make_unique<EmbreeScene>(shared_->scene.positions, shared_->scene.triangles);
    // The camera the renderer would use: the manifest over the glTF camera.
    shared_->camera = resolve_camera(load_scene(test::scene_file("paper.json")), &shared_->scene);
  }
  static void TearDownTestSuite() {
    std::cout << fmt::format("rays compared with Embree by the tests that ran: {} ({} closest-hit, {} any-hit)\n",
                             closest_rays_ + any_rays_, closest_rays_, any_rays_);
    delete shared_;
    shared_ = nullptr;
  }
  void SetUp() override {
    GpuTest::SetUp();
    caster = std::make_unique<RayCaster>(*context, shared_->bvh);
  }
  void TearDown() override {
    caster.reset();
    GpuTest::TearDown();
  }

  static const Scene& scene() { return shared_->scene; }
  static const Camera& shared_camera() { return shared_->camera; }
  static const EmbreeScene& embree() { return *shared_->embree; }
  static glm::vec3 lo() { return shared_->scene.bounds_min; }
  static glm::vec3 hi() { return shared_->scene.bounds_max; }

  // Traces `rays` on both tracers, prints the comparison and checks it; each ray compare_hits
  // counts as a failure is then adjudicated against the exact geometry (above).
  void check_closest(const std::string& name, const std::vector<gpu::Ray>& rays, const Expect& expect = {}) {
    std::vector<gpu::RayHit> reference(rays.size());
    const double embree_ms = embree().intersect(rays, reference);
    const RayCaster::Result r = caster->trace(rays);
    ASSERT_EQ(r.hits.size(), rays.size());
    closest_rays_ += rays.size();
    const RayComparison c = compare_hits(reference, r.hits, 1e-5);
    const Adjudication a = adjudicate(rays, reference, r.hits, scene().positions, scene().triangles);
    const double triangle_agreement =
        c.both_hit ? 1.0 - double(c.triangle_differs - a.verified_ties) / double(c.both_hit) : 1.0;
    const std::string line = fmt::format("{}\n  {}; triangle agreement with verified ties {:.6f}%", c.describe(),
                                         a.describe(), 100.0 * triangle_agreement);
    std::cout << fmt::format("{}: {}\n  compute {:.1f} ms ({:.2f} Mrays/s), Embree {:.1f} ms\n", name, line, r.gpu_ms,
                             double(rays.size()) / (r.gpu_ms * 1e3), embree_ms);
    RecordProperty(name, line);
    EXPECT_GE(c.agreement(), expect.agreement) << line;
    EXPECT_GE(triangle_agreement, expect.triangle_agreement) << line;
    EXPECT_EQ(a.unexplained, 0u) << line << "\n" << a.examples;
    if (expect.barycentric_edge_checks) {
      EXPECT_EQ(c.hit_miss_disagree_far_from_edge, 0u) << line;
      EXPECT_EQ(c.triangle_differs_not_tie, 0u) << line;
    }
    if (expect.raw_t_check) {
      EXPECT_EQ(c.t_error_over, 0u) << line;
    }
    // Not vacuous: a good share of the rays hit something.
    EXPECT_GE(c.both_hit, rays.size() / 10) << line;
  }

  // Any-hit queries against rtcOccluded1, and against the traversal's own closest-hit query
  // (which must find a hit exactly when the any-hit query does: both walk the tree in the same
  // order up to the first hit).
  void check_any(const std::string& name, const std::vector<gpu::Ray>& rays) {
    std::vector<uint8_t> reference(rays.size());
    shared_->embree->occluded(rays, reference);
    const RayCaster::Result any = caster->trace(rays, passes::RayQuery::Any);
    const RayCaster::Result closest = caster->trace(rays, passes::RayQuery::Closest);
    ASSERT_EQ(any.hits.size(), rays.size());
    ASSERT_EQ(closest.hits.size(), rays.size());
    any_rays_ += rays.size();
    uint64_t occluded = 0, disagree = 0, differs_from_closest = 0, closer_than_closest = 0;
    std::string where;
    for (size_t i = 0; i < rays.size(); ++i) {
      const bool g = any.hits[i].triangle != SGB_BVH_INVALID;
      const bool c = closest.hits[i].triangle != SGB_BVH_INVALID;
      occluded += reference[i];
      if (g != bool(reference[i])) {
        ++disagree;
        if (where.size() < 2000)
          where += fmt::format("  ray {}: origin {} direction {}: Embree {}, compute {}\n", i,
                               str(glm::vec3(rays[i].origin_tmin)), str(glm::vec3(rays[i].direction_tmax)),
                               reference[i] ? "occluded" : "clear", describe_hit(any.hits[i]));
      }
      if (g != c) ++differs_from_closest;
      if (g && c && any.hits[i].t < closest.hits[i].t) ++closer_than_closest;
    }
    const double agreement = 1.0 - double(disagree) / double(rays.size());
    const std::string line =
        fmt::format("{} rays: {} occluded (Embree), {} disagreements, occlusion agreement {:.6f}%; {} differ from the "
                    "closest-hit query; compute {:.1f} ms",
                    rays.size(), occluded, disagree, 100.0 * agreement, differs_from_closest, any.gpu_ms);
    std::cout << name << ": " << line << "\n";
    RecordProperty(name, line);
    EXPECT_GE(agreement, 0.9999) << line << "\n" << where;
    EXPECT_EQ(differs_from_closest, 0u) << line;
    EXPECT_EQ(closer_than_closest, 0u) << "an any-hit closer than the closest hit";
    EXPECT_GE(occluded, rays.size() / 10) << line;
  }

  std::unique_ptr<RayCaster> caster;

 private:
  static inline PaperScene* shared_ = nullptr;
  static inline uint64_t closest_rays_ = 0, any_rays_ = 0;
};

// ---- Closest hit against rtcIntersect1, one ray set per test ----------------------------------

TEST_F(BvhTraversalTest, CameraRays) {
  check_closest("camera 512x512", raysets::camera_rays(shared_camera(), kCameraSide, kCameraSide),
                Expect{.raw_t_check = true});
}

TEST_F(BvhTraversalTest, RandomRays) { check_closest("random", raysets::random_rays(lo(), hi(), kRandomRays, 1)); }

TEST_F(BvhTraversalTest, AxisAlignedRays) {
  check_closest("axis-aligned", raysets::axis_aligned_rays(lo(), hi(), kAxisAlignedRays, 2));
}

TEST_F(BvhTraversalTest, GrazingRays) {
  check_closest("grazing", raysets::grazing_rays(scene().positions, scene().triangles, kGrazingRays, 3));
}

TEST_F(BvhTraversalTest, SurfaceHemisphereRays) {
  check_closest("surface hemisphere",
                raysets::surface_hemisphere_rays(scene().positions, scene().triangles, kHemisphereRays, 4));
}

// Every ray of this set is aimed exactly at an edge or a vertex, so every ray is a boundary case:
// where the edge or vertex is on the contour seen from the origin (its triangles face opposite ways,
// or it is a mesh boundary), hit and miss are both right, and Embree's test is not watertight
// (Embree missed 37 of 210,302 vertex and edge rays inside the closed sphere below, the compute
// traversal none). Measured with seed 5: 0.23% of the rays disagree on hit/miss, 0.8% hit a nearer
// triangle on one side, and 13% hit another triangle at the same distance (the other side of the
// shared edge or vertex). So the hit/miss and triangle agreements are held to 99.5% and 99%, and,
// instead of compare_hits' barycentric edge distance (ill-conditioned for the edge-on triangles
// these rays meet), every disagreement must pass within the boundary tolerance of the disputed
// triangle (adjudicate).
TEST_F(BvhTraversalTest, EdgeAndVertexRays) {
  check_closest("edge and vertex",
                raysets::edge_vertex_rays(scene().positions, scene().triangles, lo(), hi(), kEdgeVertexRays, 5),
                Expect{.agreement = 0.995, .triangle_agreement = 0.99, .barycentric_edge_checks = false});
}

// The traversal keeps SGB_BVH_REGISTER_ENTRIES stack entries in registers and traces a ray that
// needs more again from the root with the full (shared-memory) stack; on the paper scene's bake
// rays 0.15% do. With one register entry almost every ray takes that second path, which must then
// agree with Embree just as the first does.
TEST_F(BvhTraversalTest, FullStackPathAgreesWithEmbree) {
  caster->register_stack_entries = 1;
  check_closest("random, full-stack path", raysets::random_rays(lo(), hi(), kRandomRays / 4, 11));
  check_closest("surface hemisphere, full-stack path",
                raysets::surface_hemisphere_rays(scene().positions, scene().triangles, kHemisphereRays / 4, 12));
  check_any("any-hit random, full-stack path", raysets::random_rays(lo(), hi(), 65536, 13));
}

// The bake traces with descend_to_origin (lib/bvh.glsl, sgb_bvh_descend): the steps from the root
// down to the deepest box that holds the ray's origin run in a loop of their own, which pushes the
// siblings the ray hits onto the same register stack. Rays from surfaces descend deepest (about 15
// of the paper scene's 24 levels); random rays from inside the scene's box less. With one register
// entry, most rays overflow during the descent itself and are traced again from the root.
TEST_F(BvhTraversalTest, DescentToOriginAgreesWithEmbree) {
  caster->descend_to_origin = true;
  check_closest("surface hemisphere, descent",
                raysets::surface_hemisphere_rays(scene().positions, scene().triangles, kHemisphereRays / 2, 21));
  check_closest("random, descent", raysets::random_rays(lo(), hi(), kRandomRays / 4, 22));
  check_any("any-hit surface hemisphere, descent",
            raysets::surface_hemisphere_rays(scene().positions, scene().triangles, 65536, 23));
  caster->register_stack_entries = 1;
  check_closest("surface hemisphere, descent and full-stack path",
                raysets::surface_hemisphere_rays(scene().positions, scene().triangles, kHemisphereRays / 4, 24));
}

// Scenes the paper scene does not have: none, one and three triangles (the root is a leaf, or has
// leaves for children), and a row of 2,048 quads along x that rays cross end to end, so that the
// ordered traversal pushes a far child at nearly every level of an 11-level tree: deeper than the
// register stack (SGB_BVH_REGISTER_ENTRIES); rays that start in the middle of the row push their
// far siblings during the descent to their origin (descend_to_origin) instead. Each against Embree
// ray by ray, with the register stack at its size and at one entry, with and without the descent;
// every quad is at its own x, so there are no ties. With the full-stack retrace disabled the row
// fails at both sizes (its rays overflow 9 entries) and the three triangles at one entry.
class BvhTraversalSmallScenesTest : public test::GpuTest {};

TEST_F(BvhTraversalSmallScenesTest, TinyScenesAndDeepStacksAgreeWithEmbree) {
  struct Case {
    std::string name;
    std::vector<glm::vec3> positions;
    std::vector<glm::uvec3> triangles;
  };
  std::vector<Case> cases;
  cases.push_back({"no triangles", {glm::vec3(0.0f), glm::vec3(1.0f)}, {}});
  cases.push_back({"one triangle", {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {{0, 1, 2}}});
  cases.push_back({"three triangles",
                   {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 1}, {0, 1, 1}, {0, 0, 2}, {1, 0, 2}, {0, 1, 2}},
                   {{0, 1, 2}, {3, 4, 5}, {6, 7, 8}}});
  Case row{"a row of 2048 quads", {}, {}};
  for (uint32_t i = 0; i < 2048; ++i) {
    const float x = float(i) * 0.01f;
    const uint32_t b = uint32_t(row.positions.size());
    row.positions.insert(row.positions.end(), {{x, -1, -1}, {x, 1, -1}, {x, 1, 1}, {x, -1, 1}});
    row.triangles.push_back({b, b + 1, b + 2});
    row.triangles.push_back({b, b + 2, b + 3});
  }
  cases.push_back(row);

  std::mt19937 rng(17);
  std::uniform_real_distribution<float> u(-0.9f, 0.9f);
  for (const Case& c : cases) {
    const Bvh bvh = build_bvh(c.positions, c.triangles);
    const EmbreeScene embree(c.positions, c.triangles);
    // Rays along +x and -x through the quads' interiors (the row is crossed end to end), and rays
    // from 3 units away at random points of random triangles (of the two points below when there
    // are none: those rays miss).
    std::vector<gpu::Ray> rays;
    for (uint32_t i = 0; i < 4096; ++i) {
      const float sign = i % 2 ? -1.0f : 1.0f;
      const glm::vec3 o(sign > 0 ? -1.0f : 21.5f, u(rng), u(rng));
      const glm::vec3 d = glm::normalize(glm::vec3(sign, 0.01f * u(rng), 0.01f * u(rng)));
      rays.push_back(gpu::Ray{glm::vec4(o, 0.0f), glm::vec4(d, kInf)});
    }
    // Rays from between two quads in the middle of the row, along it either way.
    for (uint32_t i = 0; i < 2048; ++i) {
      const float sign = i % 2 ? -1.0f : 1.0f;
      const glm::vec3 o(10.005f, u(rng), u(rng));
      const glm::vec3 d = glm::normalize(glm::vec3(sign, 0.01f * u(rng), 0.01f * u(rng)));
      rays.push_back(gpu::Ray{glm::vec4(o, 0.0f), glm::vec4(d, kInf)});
    }
    std::uniform_real_distribution<float> unit(0.0f, 1.0f);
    for (uint32_t i = 0; i < 4096; ++i) {
      glm::vec3 target = c.positions[i % c.positions.size()];
      if (!c.triangles.empty()) {
        const glm::uvec3 t = c.triangles[i % c.triangles.size()];
        float b1 = unit(rng), b2 = unit(rng);
        if (b1 + b2 > 1.0f) b1 = 1.0f - b1, b2 = 1.0f - b2;
        target = (1.0f - b1 - b2) * c.positions[t.x] + b1 * c.positions[t.y] + b2 * c.positions[t.z];
      }
      const glm::vec3 away = glm::normalize(glm::vec3(u(rng), u(rng), u(rng)) + glm::vec3(0.0f, 0.0f, 1e-3f));
      rays.push_back(gpu::Ray{glm::vec4(target + 3.0f * away, 0.0f), glm::vec4(-away, kInf)});
    }
    std::vector<gpu::RayHit> reference(rays.size());
    embree.intersect(rays, reference);
    uint64_t hits = 0;
    for (const gpu::RayHit& h : reference) hits += h.triangle != SGB_BVH_INVALID;
    if (!c.triangles.empty()) {
      EXPECT_GT(hits, rays.size() / 4) << c.name << ": too few hits to tell anything";
    }
    for (const uint32_t variant : {0u, 1u, 2u, 3u}) {
      const uint32_t entries = variant % 2 ? 1u : uint32_t(SGB_BVH_REGISTER_ENTRIES);
      const bool descend = variant >= 2;
      RayCaster caster(*context, bvh);
      caster.register_stack_entries = entries;
      caster.descend_to_origin = descend;
      const RayCaster::Result r = caster.trace(rays);
      uint64_t wrong = 0;
      std::string first;
      for (size_t i = 0; i < rays.size(); ++i) {
        const gpu::RayHit& a = r.hits[i];
        const gpu::RayHit& b = reference[i];
        const bool same = a.triangle == b.triangle &&
                          (b.triangle == SGB_BVH_INVALID || std::abs(a.t - b.t) <= 1e-5f * std::max(1.0f, b.t));
        if (!same && wrong++ == 0)
          first = fmt::format("ray {}: compute triangle {} t {}, Embree triangle {} t {}", i, a.triangle, a.t, b.triangle, b.t);
      }
      EXPECT_EQ(wrong, 0u) << c.name << ", " << entries << " register entries" << (descend ? ", descent" : "")
                           << "; first: " << first;
    }
  }
}

// EmbreeScene counts hits in the open interval (t_min, t_max), as the compute traversal does;
// Embree's own segment is closed, so EmbreeScene narrows it (embree_segment). Rays that start
// exactly on a triangle and leave it must not hit it at t = 0: the paper scene's bake has seven
// vertices in the plane of the red box's front face, where Embree reported 46,259 such hits
// against the compute bake's misses. Fails with Embree's tnear passed through unchanged (every
// ray hits at t = 0). The compute traversal is not held to this: the watertight test's t is
// rounded, so from a point exactly on a plane about a fifth of these rays hit at t ~ 1e-8; rays are
// meant to start off their surface (sgb_offset_ray_origin).
TEST_F(BvhTraversalSmallScenesTest, EmbreeCountsNoHitAtTMin) {
  const std::vector<glm::vec3> positions{{-2, -2, 0}, {2, -2, 0}, {0, 2, 0}};
  const std::vector<glm::uvec3> triangles{{0, 1, 2}};
  const EmbreeScene embree(positions, triangles);
  std::mt19937 rng(29);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<gpu::Ray> rays, crossing;
  for (uint32_t i = 0; i < 1024; ++i) {
    const glm::vec3 o(0.5f * u(rng), 0.5f * u(rng), 0.0f);  // on the triangle, z exactly 0
    const glm::vec3 d = glm::normalize(glm::vec3(u(rng), u(rng), u(rng) + (i % 2 ? 0.1f : -0.1f)));
    rays.push_back(gpu::Ray{glm::vec4(o, 0.0f), glm::vec4(d, kInf)});
    // The same lines from one unit back: each hits the triangle at t = 1.
    crossing.push_back(gpu::Ray{glm::vec4(o - d, 0.0f), glm::vec4(d, kInf)});
  }
  std::vector<gpu::RayHit> hits(rays.size());
  std::vector<uint8_t> occluded(rays.size());
  embree.intersect(rays, hits);
  embree.occluded(rays, occluded);
  EXPECT_EQ(std::count_if(hits.begin(), hits.end(), [](const gpu::RayHit& h) { return h.triangle != SGB_BVH_INVALID; }), 0);
  EXPECT_EQ(std::count(occluded.begin(), occluded.end(), uint8_t(1)), 0);
  // Not a test that misses everything: the crossing rays hit, at t = 1.
  embree.intersect(crossing, hits);
  embree.occluded(crossing, occluded);
  for (size_t i = 0; i < hits.size(); ++i) {
    ASSERT_EQ(hits[i].triangle, 0u) << "crossing ray " << i;
    EXPECT_NEAR(hits[i].t, 1.0f, 1e-5f) << "crossing ray " << i;
    EXPECT_EQ(occluded[i], 1u) << "crossing ray " << i;
  }
}

// ---- Any hit against rtcOccluded1 -------------------------------------------------------------

TEST_F(BvhTraversalTest, AnyHitSurfaceHemisphereRays) {
  check_any("any-hit surface hemisphere",
            raysets::surface_hemisphere_rays(scene().positions, scene().triangles, 131072, 6));
}

TEST_F(BvhTraversalTest, AnyHitRandomRays) { check_any("any-hit random", raysets::random_rays(lo(), hi(), 131072, 7)); }

// ---- The start triangle ------------------------------------------------------------------------

// Rays that start exactly on a triangle (a barycentric point, no offset) in every direction, with
// that triangle ignored: it is never reported, by either query. Without ignore_triangle the same
// rays do hit it (t a rounding error away from 0), so the check is not vacuous. The other answers
// must be Embree's wherever Embree did not stop at the start triangle itself.
TEST_F(BvhTraversalTest, IgnoredStartTriangleIsNeverReported) {
  const auto& pos = scene().positions;
  const auto& tris = scene().triangles;
  std::mt19937_64 rng(8);
  std::uniform_int_distribution<size_t> pick(0, tris.size() - 1);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  constexpr int kTriangles = 12;
  constexpr size_t kRaysPerTriangle = 4096;
  uint64_t self_reported = 0, self_reported_any = 0, control_self_hits = 0;
  std::vector<gpu::Ray> compared_rays;
  std::vector<gpu::RayHit> compared_reference, compared_tested;
  for (int k = 0; k < kTriangles; ++k) {
    const uint32_t id = uint32_t(pick(rng));
    const glm::vec3 a = pos[tris[id].x], b = pos[tris[id].y], c = pos[tris[id].z];
    std::vector<gpu::Ray> rays(kRaysPerTriangle);
    for (gpu::Ray& r : rays) {
      float r1 = u(rng), r2 = u(rng);
      if (r1 + r2 > 1.0f) r1 = 1.0f - r1, r2 = 1.0f - r2;
      const float z = 1.0f - 2.0f * u(rng), phi = 2.0f * float(M_PI) * u(rng);
      const float rr = std::sqrt(std::max(0.0f, 1.0f - z * z));
      r = gpu::Ray{glm::vec4(a + r1 * (b - a) + r2 * (c - a), 0.0f),
                   glm::vec4(rr * std::cos(phi), rr * std::sin(phi), z, kInf)};
    }
    const RayCaster::Result closest = caster->trace(rays, passes::RayQuery::Closest, id);
    const RayCaster::Result any = caster->trace(rays, passes::RayQuery::Any, id);
    const RayCaster::Result control = caster->trace(rays, passes::RayQuery::Closest, SGB_BVH_INVALID);
    std::vector<gpu::RayHit> reference(rays.size());
    embree().intersect(rays, reference);
    for (size_t i = 0; i < rays.size(); ++i) {
      self_reported += closest.hits[i].triangle == id;
      self_reported_any += any.hits[i].triangle == id;
      control_self_hits += control.hits[i].triangle == id;
      if (reference[i].triangle != id) {
        compared_rays.push_back(rays[i]);
        compared_reference.push_back(reference[i]);
        compared_tested.push_back(closest.hits[i]);
      }
    }
  }
  const RayComparison c = compare_hits(compared_reference, compared_tested, 1e-5);
  const Adjudication adj = adjudicate(compared_rays, compared_reference, compared_tested, pos, tris);
  const std::string line = fmt::format(
      "{} rays from {} triangles: start triangle reported {} times (closest) and {} (any) with it ignored, {} times "
      "without; where Embree did not hit the start triangle: {}\n  {}",
      kTriangles * kRaysPerTriangle, kTriangles, self_reported, self_reported_any, control_self_hits, c.describe(),
      adj.describe());
  std::cout << "ignored start triangle: " << line << "\n";
  RecordProperty("ignored start triangle", line);
  EXPECT_EQ(self_reported, 0u) << line;
  EXPECT_EQ(self_reported_any, 0u) << line;
  EXPECT_GT(control_self_hits, 0u) << "no ray hit its start triangle without ignore_triangle: the check proves nothing";
  EXPECT_GE(c.agreement(), 0.9999) << line;
  EXPECT_EQ(c.hit_miss_disagree_far_from_edge, 0u) << line;
  EXPECT_EQ(c.triangle_differs_not_tie, 0u) << line;
  EXPECT_EQ(adj.unexplained, 0u) << line << "\n" << adj.examples;
}

// ---- Watertightness ----------------------------------------------------------------------------

// From inside the procedural scene's closed sphere, rays aimed exactly at every vertex of the
// sphere, at every edge's midpoint and at a random point of every edge: a watertight test hits
// every one of them (a ray through a shared edge or vertex hits at least one of its triangles), at
// the distance of the point it was aimed at. Each ray twice: direction = target - origin (the ray
// passes through the target up to the subtraction's rounding, t = 1) and normalized (t = the
// target's distance).
TEST_F(BvhTraversalTest, ClosedSphereIsWatertightAtVerticesAndEdges) {
  const raysets::TriangleSoup s = raysets::procedural_scene(128);
  const glm::vec3 centre(0.0f, 0.5f, 0.0f);
  const float radius = 0.5f;
  auto on_sphere = [&](uint32_t v) { return std::fabs(glm::length(s.positions[v] - centre) - radius) < 1e-5f; };
  std::vector<glm::uvec3> sphere;
  for (const glm::uvec3& t : s.triangles)
    if (on_sphere(t.x) && on_sphere(t.y) && on_sphere(t.z)) sphere.push_back(t);
  ASSERT_GT(sphere.size(), 10000u);

  std::vector<glm::vec3> targets;
  std::vector<uint8_t> vertex_seen(s.positions.size(), 0);
  size_t vertex_targets = 0;
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (const glm::uvec3& t : sphere)
    for (int k = 0; k < 3; ++k) {
      const glm::vec3 a = s.positions[t[k]], b = s.positions[t[(k + 1) % 3]];
      if (!vertex_seen[t[k]]) {
        vertex_seen[t[k]] = 1;
        targets.push_back(a);
        ++vertex_targets;
      }
      targets.push_back(0.5f * (a + b));
      targets.push_back(a + u(rng) * (b - a));
    }

  const Bvh bvh = build_bvh(s.positions, s.triangles);
  RayCaster sphere_caster(*context, bvh);
  EmbreeScene sphere_embree(s.positions, s.triangles);
  for (const glm::vec3 origin : {centre, glm::vec3(0.11f, 0.57f, -0.06f)}) {
    std::vector<gpu::Ray> rays;
    std::vector<float> expected_t;
    for (const glm::vec3& target : targets) {
      const glm::vec3 d = target - origin;
      rays.push_back(gpu::Ray{glm::vec4(origin, 0.0f), glm::vec4(d, kInf)});
      expected_t.push_back(1.0f);
      rays.push_back(gpu::Ray{glm::vec4(origin, 0.0f), glm::vec4(glm::normalize(d), kInf)});
      expected_t.push_back(glm::length(d));
    }
    const RayCaster::Result r = sphere_caster.trace(rays);
    std::vector<gpu::RayHit> reference(rays.size());
    sphere_embree.intersect(rays, reference);
    uint64_t misses = 0, wrong_t = 0, embree_misses = 0;
    std::string where;
    for (size_t i = 0; i < rays.size(); ++i) {
      embree_misses += reference[i].triangle == SGB_BVH_INVALID;
      const gpu::RayHit& h = r.hits[i];
      const bool miss = h.triangle == SGB_BVH_INVALID;
      const bool off = !miss && std::fabs(h.t / expected_t[i] - 1.0f) > 1e-5f;
      misses += miss;
      wrong_t += off;
      if ((miss || off) && where.size() < 2000)
        where += fmt::format("  ray {}: origin {} direction {} (expected t {:.9g}): {}\n", i, str(origin),
                             str(glm::vec3(rays[i].direction_tmax)), expected_t[i], describe_hit(h));
    }
    const std::string line = fmt::format(
        "{} rays from {} at {} sphere vertices and {} edge points: {} misses, {} at the wrong distance (Embree: {} "
        "misses)",
        rays.size(), str(origin), vertex_targets, targets.size() - vertex_targets, misses, wrong_t, embree_misses);
    std::cout << "watertight sphere: " << line << "\n";
    RecordProperty("watertight sphere " + str(origin), line);
    EXPECT_EQ(misses, 0u) << line << "\n" << where;
    EXPECT_EQ(wrong_t, 0u) << line << "\n" << where;
  }
}

}  // namespace
}  // namespace sgb
