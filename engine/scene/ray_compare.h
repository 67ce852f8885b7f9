#pragma once
// Compares the compute traversal's hits with Embree's on the same rays (tests and benchmarks).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>
#include <string>

#include <fmt/format.h>

#include "shared/bvh.h"

namespace sgb {

struct RayComparison {
  uint64_t rays = 0;
  uint64_t both_miss = 0, both_hit = 0;
  uint64_t hit_miss_disagree = 0;          // one hits, the other misses
  uint64_t hit_miss_disagree_far_from_edge = 0;  // ... and the hit is not within edge_eps of an edge
  uint64_t triangle_differs = 0;           // both hit, other triangle
  uint64_t triangle_differs_not_tie = 0;   // ... at another distance (a real error)
  uint64_t t_error_over = 0;               // same triangle, relative t error above t_tolerance
  double max_t_rel_error = 0.0;            // same triangle

  double agreement() const { return rays ? 1.0 - double(hit_miss_disagree) / double(rays) : 1.0; }
  double triangle_agreement() const { return both_hit ? 1.0 - double(triangle_differs) / double(both_hit) : 1.0; }
  std::string describe() const {
    return fmt::format(
        "{} rays: {} both hit, {} both miss, {} hit/miss disagreements ({} far from an edge), agreement {:.6f}%; "
        "{} other triangle ({} not an edge tie), triangle agreement {:.6f}%; max relative t error {:.3g} ({} over)",
        rays, both_hit, both_miss, hit_miss_disagree, hit_miss_disagree_far_from_edge, 100.0 * agreement(), triangle_differs,
        triangle_differs_not_tie, 100.0 * triangle_agreement(), max_t_rel_error, t_error_over);
  }
};

inline float edge_distance(const gpu::RayHit& h) { return std::min({h.u, h.v, 1.0f - h.u - h.v}); }

inline RayComparison compare_hits(std::span<const gpu::RayHit> reference, std::span<const gpu::RayHit> tested,
                                  double t_tolerance = 1e-5, float edge_eps = 1e-3f) {
  RayComparison c;
  c.rays = reference.size();
  for (size_t i = 0; i < reference.size(); ++i) {
    const gpu::RayHit& e = reference[i];
    const gpu::RayHit& g = tested[i];
    const bool eh = e.triangle != SGB_BVH_INVALID, gh = g.triangle != SGB_BVH_INVALID;
    if (!eh && !gh) {
      ++c.both_miss;
      continue;
    }
    if (eh != gh) {
      ++c.hit_miss_disagree;
      if (edge_distance(eh ? e : g) > edge_eps) ++c.hit_miss_disagree_far_from_edge;
      continue;
    }
    ++c.both_hit;
    const double rel = std::fabs(double(g.t) - double(e.t)) / std::max(double(std::fabs(e.t)), 1e-12);
    if (e.triangle != g.triangle) {
      ++c.triangle_differs;
      // A tie: the same distance (a shared edge or vertex, or coplanar overlapping faces such as a box
      // standing on a floor): either answer is right.
      const bool tie = rel <= t_tolerance;
      if (!tie) ++c.triangle_differs_not_tie;
      continue;
    }
    c.max_t_rel_error = std::max(c.max_t_rel_error, rel);
    if (rel > t_tolerance) ++c.t_error_over;
  }
  return c;
}

}  // namespace sgb
