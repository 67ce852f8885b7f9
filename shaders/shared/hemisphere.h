#ifndef SGB_SHARED_HEMISPHERE_H
#define SGB_SHARED_HEMISPHERE_H
// The per-vertex distance maps' geometry (METHOD.md section 3, decisions 1-3), one source for the
// bake (C++ and compute) and the renderer (GLSL), so both build the same directions.
//
// Vertex frame: from the unit normal alone (Duff et al. 2017, JCGT 6(1), "Building an
//   orthonormal basis, revisited"); columns (t, b, n); local z is the normal. n.z >= 0 takes the
//   first branch (written as a comparison, not sign(), which is 0 at 0 in GLSL).
// Mapping: equal-area. A texel's centre s in [0,1]^2 goes to the unit disk by the concentric
//   map (Shirley and Chiu 1997), then to the hemisphere by Lambert's azimuthal equal-area lift
//   z = 1 - r^2, xy = disk * sqrt(2 - r^2). Every texel covers the same solid angle 2 pi / R^2,
//   so PCA's least squares weigh every direction alike. Texel (i, j) of an R x R map is row j,
//   column i, centre ((i + 0.5) / R, (j + 0.5) / R).
// Distances: encoded as y = s / (s + d) with s the bake's distance scale (a fraction of the scene
//   bound): 1 at contact, 0.5 at d = s, and a miss (d = infinity) is 0, the limit of far hits, so
//   PCA sees no jump between a far hit and a miss. A reconstructed value carries PCA's error, so
//   "miss" is decided by a threshold: a value at or below sgb_miss_threshold(s, D) decodes to a
//   distance beyond D, the scene's diagonal, where nothing in the scene can be.
#include "shared/common.h"

#define SGB_HEMISPHERE_MAPPING_EQUAL_AREA 1u
#define SGB_DISTANCE_ENCODING_SCALED_INVERSE 1u

#ifdef __cplusplus
#include <cmath>
namespace sgb::gpu {
using glm::mat3;
using glm::vec3;
// GLSL's built-ins for floats, so the functions below read the same in both languages.
using std::abs;
using std::sqrt;
using std::min;
inline float clamp(float x, float lo, float hi) { return x < lo ? lo : (x > hi ? hi : x); }
#define SGB_INLINE inline
}  // namespace sgb::gpu
#else
#define SGB_INLINE
#endif

SGB_GPU_BEGIN

SGB_INLINE mat3 sgb_vertex_frame(vec3 n) {
  float s = n.z >= 0.0f ? 1.0f : -1.0f;
  float a = -1.0f / (s + n.z);
  float b = n.x * n.y * a;
  vec3 t = vec3(1.0f + s * n.x * n.x * a, s * b, -s * n.x);
  vec3 bt = vec3(b, s + n.y * n.y * a, -n.y);
  return mat3(t, bt, n);
}

// No built-in trigonometry below: Vulkan allows sin/cos an absolute error of 2^-11 and atan 4096
// ULPs, which would move a texel's direction by up to 1e-3 between the bake, the renderer and the
// host. The concentric map only needs sin and cos on [-pi/4, pi/4] (Taylor to x^9 and x^10:
// truncation below 2e-9) and atan on [-1, 1] (range reduction by pi/6, Taylor to x^11: 5e-8).
SGB_INLINE float sgb_sin_quarter(float x) {
  float x2 = x * x;
  return x * (1.0f + x2 * (-1.0f / 6.0f + x2 * (1.0f / 120.0f + x2 * (-1.0f / 5040.0f + x2 * (1.0f / 362880.0f)))));
}
SGB_INLINE float sgb_cos_quarter(float x) {
  float x2 = x * x;
  return 1.0f + x2 * (-0.5f + x2 * (1.0f / 24.0f + x2 * (-1.0f / 720.0f + x2 * (1.0f / 40320.0f + x2 * (-1.0f / 3628800.0f)))));
}
SGB_INLINE float sgb_atan_unit(float v) {  // v in [-1, 1]
  float a = abs(v);
  float base = 0.0f;
  if (a > 0.26794919f) {  // tan(pi / 12): atan(a) = pi/6 + atan((sqrt(3) a - 1) / (a + sqrt(3)))
    a = (1.7320508f * a - 1.0f) / (a + 1.7320508f);
    base = 0.52359878f;
  }
  float a2 = a * a;
  float t = base + a * (1.0f + a2 * (-1.0f / 3.0f + a2 * (1.0f / 5.0f + a2 * (-1.0f / 7.0f + a2 * (1.0f / 9.0f + a2 * (-1.0f / 11.0f))))));
  return v < 0.0f ? -t : t;
}

// [0,1]^2 -> unit disk (concentric): p = 2 s - 1; where |p.x| > |p.y|, radius p.x at angle
// (pi/4) p.y / p.x; elsewhere radius p.y at angle pi/2 - (pi/4) p.x / p.y.
// Written without branches (one division, one sine and one cosine, then selects): GPUs and lavapipe
// run both sides of a branch their lanes disagree on. The same operations as the two-branch form.
SGB_INLINE vec2 sgb_square_to_disk(vec2 s) {
  float px = 2.0f * s.x - 1.0f, py = 2.0f * s.y - 1.0f;
  bool wide = abs(px) > abs(py);
  float r = wide ? px : py;      // the radius (signed)
  float other = wide ? py : px;
  float angle = r != 0.0f ? 0.78539816f * (other / r) : 0.0f;  // cos(pi/2 - theta) = sin(theta)
  float c = r * sgb_cos_quarter(angle), sn = r * sgb_sin_quarter(angle);
  return wide ? vec2(c, sn) : vec2(sn, c);
}

// Unit disk -> [0,1]^2, the inverse of sgb_square_to_disk: the branch follows from |x| >= |y|.
SGB_INLINE vec2 sgb_disk_to_square(vec2 d) {
  float len = sqrt(d.x * d.x + d.y * d.y);
  if (len == 0.0f) return vec2(0.5f, 0.5f);
  float px, py;
  if (abs(d.x) >= abs(d.y)) {
    px = d.x < 0.0f ? -len : len;
    py = px * sgb_atan_unit(d.y / d.x) / 0.78539816f;
  } else {
    py = d.y < 0.0f ? -len : len;
    px = py * sgb_atan_unit(d.x / d.y) / 0.78539816f;
  }
  return vec2(clamp(0.5f * (px + 1.0f), 0.0f, 1.0f), clamp(0.5f * (py + 1.0f), 0.0f, 1.0f));
}

// Map coordinate s in [0,1]^2 -> unit direction in the vertex frame (z >= 0).
SGB_INLINE vec3 sgb_hemisphere_direction(vec2 s) {
  vec2 d = sgb_square_to_disk(s);
  float r2 = min(d.x * d.x + d.y * d.y, 1.0f);
  float k = sqrt(2.0f - r2);
  return vec3(d.x * k, d.y * k, 1.0f - r2);
}

// Unit direction in the vertex frame (z >= 0) -> map coordinate in [0,1]^2.
SGB_INLINE vec2 sgb_hemisphere_coordinate(vec3 l) {
  float z = clamp(l.z, 0.0f, 1.0f);
  float k = 1.0f / sqrt(1.0f + z);  // |disk| = sqrt(1 - z) and |l.xy| = sqrt(1 - z^2)
  return sgb_disk_to_square(vec2(l.x * k, l.y * k));
}

SGB_INLINE float sgb_encode_distance(float d, float scale) { return scale / (scale + d); }
// The encoded value of the scene's diagonal: anything at or below it is a miss.
SGB_INLINE float sgb_miss_threshold(float scale, float scene_diagonal) { return scale / (scale + scene_diagonal); }
// Returns a negative value for a miss (y at or below miss_below); clamps y above 1 (PCA noise) to
// contact.
SGB_INLINE float sgb_decode_distance(float y, float scale, float miss_below) {
  return y <= miss_below ? -1.0f : scale * (1.0f / min(y, 1.0f) - 1.0f);
}

SGB_GPU_END

#endif
