// BVH traversal (layout: shared/bvh.h). The including shader declares, before including this file,
//   uniform usamplerBuffer bvh_node_texels;  uniform samplerBuffer bvh_triangle_texels;
// (or declares them as images and defines SGB_BVH_NODE_TEXEL and SGB_BVH_TRIANGLE_TEXEL: below)
// and defines SGB_BVH_GROUP_SIZE (invocations per work group). No recursion: one loop of node steps
// and triangle tests (sgb_trace_loop) with the stack in registers, and SGB_BVH_MAX_DEPTH entries
// per invocation of shared memory for the rare ray that needs a deeper stack (sgb_trace). Why it
// is built this way for lavapipe, and what was measured: NOTES.md, "the BVH traversal on lavapipe".
//
// Robustness:
// - Triangles: the watertight test of Woop, Benthin and Wald (JCGT 2013): vertices are sheared into
//   the ray's space (largest direction axis as z), and the 2D edge functions are computed `precise`
//   (no FMA contraction), so an edge shared by two triangles gives exactly opposite values in both:
//   a ray through an edge or a vertex hits at least one of its triangles. Both faces count.
// - Boxes: the slab test with the far distance scaled up (Ize, JCGT 2013; sgb_ray_child_box), so
//   that rounding never culls a box the ray touches; zero direction components are replaced by tiny
//   ones of the same sign instead of producing NaN from 0 * inf.
// - Rays that start on a surface: the caller offsets the origin (sgb_offset_ray_origin) and may name
//   the triangle it starts on (ignore_triangle), which is then never reported.
#ifndef SGB_LIB_BVH_GLSL
#define SGB_LIB_BVH_GLSL

#include "lib/bvh_records.glsl"

// How the tables are read; a shader that declares them as images defines these first.
#ifndef SGB_BVH_NODE_TEXEL
#define SGB_BVH_NODE_TEXEL(i) texelFetch(bvh_node_texels, i)
#endif
#ifndef SGB_BVH_TRIANGLE_TEXEL
#define SGB_BVH_TRIANGLE_TEXEL(i) texelFetch(bvh_triangle_texels, i)
#endif
#ifndef SGB_BVH_PATH_TEXEL
#define SGB_BVH_PATH_TEXEL(i) texelFetch(bvh_origin_paths, i)
#endif

// How many stack entries stay in registers (at most SGB_BVH_REGISTER_ENTRIES); the ray-cast
// kernel makes it a specialization constant so that tests can send every ray down the full-stack
// path.
#ifndef SGB_BVH_STACK_REGISTERS
#define SGB_BVH_STACK_REGISTERS SGB_BVH_REGISTER_ENTRIES
#endif

// Entry k of invocation i at [k * group size + i]: neighbouring invocations touch neighbouring words.
shared uint sgb_bvh_stack[SGB_BVH_MAX_DEPTH * SGB_BVH_GROUP_SIZE];

struct SgbRayQuery {
  vec3 origin;
  vec3 direction;
  vec3 inv_direction;
  ivec3 axes;     // kx, ky, kz of the watertight test (kz: the direction's largest axis)
  vec3 shear;     // Sx, Sy, Sz
  float t_min;
  vec3 rotated_origin;  // (origin[kx], origin[ky], origin[kz]): SGB_BVH_ROTATED_TRIANGLES
};

SgbRayQuery sgb_make_ray_query(vec3 origin, vec3 direction, float t_min) {
  SgbRayQuery q;
  q.origin = origin;
  q.direction = direction;
  q.t_min = t_min;
  q.inv_direction = 1.0 / sgb_safe_direction(direction);
  vec3 a = abs(direction);
  int kz = a.x > a.y ? (a.x > a.z ? 0 : 2) : (a.y > a.z ? 1 : 2);
  int kx = kz == 2 ? 0 : kz + 1;
  int ky = kx == 2 ? 0 : kx + 1;
#ifndef SGB_BVH_ROTATED_TRIANGLES
  // Keep the winding. Both faces count, so the results do not depend on it: swapping kx and ky
  // negates u, v, w, det and t_scaled exactly and leaves t and the barycentrics as they are. The
  // rotated triangles (below) store the three cyclic rotations only.
  if (direction[kz] < 0.0) { int tmp = kx; kx = ky; ky = tmp; }
#endif
  q.axes = ivec3(kx, ky, kz);
  q.rotated_origin = vec3(origin[kx], origin[ky], origin[kz]);
  q.shear = vec3(direction[kx] / direction[kz], direction[ky] / direction[kz], 1.0 / direction[kz]);
  return q;
}

// Spawn point for a ray leaving a surface at p with geometric normal ng (facing the side the ray
// leaves to): offset in integer ULPs of p, so it works at any scene scale (Waechter and Binder,
// Ray Tracing Gems, chapter 6).
vec3 sgb_offset_ray_origin(vec3 p, vec3 ng) {
  const float origin = 1.0 / 32.0;
  const float float_scale = 1.0 / 65536.0;
  const float int_scale = 256.0;
  ivec3 of_i = ivec3(int_scale * ng);
  vec3 p_i = vec3(intBitsToFloat(floatBitsToInt(p.x) + (p.x < 0.0 ? -of_i.x : of_i.x)),
                  intBitsToFloat(floatBitsToInt(p.y) + (p.y < 0.0 ? -of_i.y : of_i.y)),
                  intBitsToFloat(floatBitsToInt(p.z) + (p.z < 0.0 ? -of_i.z : of_i.z)));
  return vec3(abs(p.x) < origin ? p.x + float_scale * ng.x : p_i.x,
              abs(p.y) < origin ? p.y + float_scale * ng.y : p_i.y,
              abs(p.z) < origin ? p.z + float_scale * ng.z : p_i.z);
}

// Woop et al.'s test, in pieces that the triangle and the pair tests share. A vertex already
// translated to the origin and rotated to (kx, ky, kz), sheared into the ray's 2D space:
vec2 sgb_sheared(SgbRayQuery q, vec3 p) {
  precise float x = p.x - q.shear.x * p.z;
  precise float y = p.y - q.shear.y * p.z;
  return vec2(x, y);
}
// The edge function of the sheared edge p -> q, exactly -sgb_edge(q, p) (no FMA contraction): an
// edge shared by two triangles gives opposite values in both, so no ray slips between them.
float sgb_edge(vec2 p, vec2 q) {
  precise float e = q.x * p.y - q.y * p.x;
  return e;
}
// True when the ray passes through the triangle whose edge functions are u, v, w (either face, or
// on an edge).
bool sgb_edges_inside(float u, float v, float w) {
  return !((u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0));
}
// The hit distance times the determinant u + v + w, from the vertices' unsheared z.
float sgb_scaled_distance(SgbRayQuery q, float u, float v, float w, float az, float bz, float cz) {
  return u * (q.shear.z * az) + v * (q.shear.z * bz) + w * (q.shear.z * cz);
}

// The triangle test. On a hit closer than t_max, updates t_max and returns the barycentrics of v1
// and v2 in uv (Embree's u, v). a, b, c are the vertices minus the origin with the components
// already in the order (kx, ky, kz).
bool sgb_ray_sheared_triangle(SgbRayQuery q, vec3 a, vec3 b, vec3 c, inout float t_max, out vec2 uv) {
  vec2 a2 = sgb_sheared(q, a), b2 = sgb_sheared(q, b), c2 = sgb_sheared(q, c);
  float u = sgb_edge(b2, c2);
  float v = sgb_edge(c2, a2);
  float w = sgb_edge(a2, b2);
  uv = vec2(0.0);
  if (!sgb_edges_inside(u, v, w)) return false;
  float det = u + v + w;
  if (det == 0.0) return false;
  float inv_det = 1.0 / det;
  float t = sgb_scaled_distance(q, u, v, w, a.z, b.z, c.z) * inv_det;
  if (!(t > q.t_min && t < t_max)) return false;
  t_max = t;
  uv = vec2(v, w) * inv_det;
  return true;
}

bool sgb_ray_triangle(SgbRayQuery q, vec3 v0, vec3 v1, vec3 v2, inout float t_max, out vec2 uv) {
  precise vec3 a = v0 - q.origin;
  precise vec3 b = v1 - q.origin;
  precise vec3 c = v2 - q.origin;
  int kx = q.axes.x, ky = q.axes.y, kz = q.axes.z;
  return sgb_ray_sheared_triangle(q, vec3(a[kx], a[ky], a[kz]), vec3(b[kx], b[ky], b[kz]), vec3(c[kx], c[ky], c[kz]),
                                  t_max, uv);
}

// With SGB_BVH_ROTATED_TRIANGLES the triangle table holds every triangle three times
// (bvh_rotated_triangle_texels, engine/scene/bvh.h): rotation k has its vertices' components in
// the order (k + 1, k + 2, k) mod 3, which is (kx, ky, kz) for rays whose largest direction axis
// is k. The test then picks no components per lane (18 selects a triangle on lavapipe) and
// gives bit for bit the same t and barycentrics.
bool sgb_ray_rotated_triangle(SgbRayQuery q, vec3 v0, vec3 v1, vec3 v2, inout float t_max, out vec2 uv) {
  precise vec3 a = v0 - q.rotated_origin;
  precise vec3 b = v1 - q.rotated_origin;
  precise vec3 c = v2 - q.rotated_origin;
  return sgb_ray_sheared_triangle(q, a, b, c, t_max, uv);
}

// min and max as selects: GLSL's min and max return the operand that is not NaN, which lavapipe
// builds from a compare and a blend around each vminps/vmaxps; a select on `<` is one vminps.
// The box test's operands are never NaN (no 0 * inf: see sgb_make_ray_query).
float sgb_fast_min(float a, float b) { return a < b ? a : b; }
float sgb_fast_max(float a, float b) { return a > b ? a : b; }
vec3 sgb_fast_min(vec3 a, vec3 b) { return mix(b, a, lessThan(a, b)); }
vec3 sgb_fast_max(vec3 a, vec3 b) { return mix(b, a, greaterThan(a, b)); }

// The child boxes' grid seen from the ray: a grid coordinate q along axis a is crossed at
// t = q * scale_t[a] + origin_t[a], one fused multiply-add instead of decoding the box and then
// subtracting the origin and scaling. Rounding: t is off by at most a few ulps of |t| (covered by
// the far distance's 1 + 2 gamma(5), after Ize, JCGT 2013) plus a few ulps of the box's own extent,
// far less than the extra grid step by which the builder rounds every box outwards.
struct SgbBvhGrid {
  vec3 scale_t;
  vec3 origin_t;
  vec3 ray_origin;  // the ray's origin in grid units (sgb_bvh_descend)
};

SgbBvhGrid sgb_bvh_grid(SgbRayQuery q) {
  vec3 origin = uintBitsToFloat(SGB_BVH_NODE_TEXEL(0).xyz);
  vec3 scale = uintBitsToFloat(SGB_BVH_NODE_TEXEL(1).xyz);
  SgbBvhGrid g;
  g.scale_t = scale * q.inv_direction;
  g.origin_t = (origin - q.origin) * q.inv_direction;
  g.ray_origin = (q.origin - origin) / scale;
  return g;
}


// Entry distance of the ray into a child's box; true when it enters before t_max.
bool sgb_ray_child_box(SgbRayQuery q, SgbBvhGrid g, uvec4 c, float t_max, out float t_enter) {
  vec3 t0 = sgb_child_lo(c) * g.scale_t + g.origin_t;
  vec3 t1 = sgb_child_hi(c) * g.scale_t + g.origin_t;
  vec3 tn = sgb_fast_min(t0, t1);
  vec3 tf = sgb_fast_max(t0, t1);
  float enter = sgb_fast_max(sgb_fast_max(tn.x, tn.y), sgb_fast_max(tn.z, q.t_min));
  float leave = sgb_fast_min(sgb_fast_min(tf.x, tf.y), sgb_fast_min(tf.z, t_max)) * 1.0000006;  // 1 + 2 gamma(5)
  t_enter = enter;
  return enter <= leave;
}

// Triangle i (leaf order) as the ray's test wants it: texels 3 i to 3 i + 2, or with
// SGB_BVH_ROTATED_TRIANGLES its rotation kz, texels 3 (3 i + kz) to 3 (3 i + kz) + 2.
BvhTriangle sgb_bvh_triangle(SgbRayQuery q, uint i) {
#ifdef SGB_BVH_ROTATED_TRIANGLES
  int b = (int(i) * 3 + q.axes.z) * 3;
#else
  int b = int(i) * 3;
#endif
  return BvhTriangle(SGB_BVH_TRIANGLE_TEXEL(b), SGB_BVH_TRIANGLE_TEXEL(b + 1),
                     SGB_BVH_TRIANGLE_TEXEL(b + 2));
}

// A BVH built with triangle pairs (engine/scene/bvh.h, BvhBuildOptions::triangle_pairs) has leaf
// entries of two triangles (a, b, c) and (a, c, d) that share the edge (c, a), read as one rotated
// entry of 3 texels (bvh_rotated_triangle_pairs: a.xyz b.x | b.yz c.xy | c.z d.xyz). A shader that
// traverses one defines SGB_BVH_TRIANGLE_PAIRS as a boolean (a specialization constant) next to
// SGB_BVH_ROTATED_TRIANGLES; the loop then tests a pair per iteration and reports the hit's leaf
// entry instead of a triangle id (there is none in the table), so ignore_triangle must be
// SGB_BVH_INVALID. Half the texels of two triangle tests, five edge functions instead of six.
#ifndef SGB_BVH_TRIANGLE_PAIRS
#define SGB_BVH_TRIANGLE_PAIRS false
#endif

// The watertight test on both triangles of a pair (each exactly as sgb_ray_sheared_triangle: the
// shared edge's function is computed once, negated for the second triangle, which is exact, so the
// pair stays watertight with its neighbours). A lone triangle's second has d = c: its determinant
// is exactly 0 and it is never hit.
bool sgb_bvh_ray_pair(SgbRayQuery q, BvhTriangle p, inout float t_max) {
  precise vec3 a = p.v0.xyz - q.rotated_origin;
  precise vec3 b = vec3(p.v0.w, p.v1.xy) - q.rotated_origin;
  precise vec3 c = vec3(p.v1.zw, p.v2.x) - q.rotated_origin;
  precise vec3 d = p.v2.yzw - q.rotated_origin;
  vec2 a2 = sgb_sheared(q, a), b2 = sgb_sheared(q, b), c2 = sgb_sheared(q, c), d2 = sgb_sheared(q, d);
  float e_bc = sgb_edge(b2, c2);
  float e_ca = sgb_edge(c2, a2);
  float e_ab = sgb_edge(a2, b2);
  float e_cd = sgb_edge(c2, d2);
  float e_da = sgb_edge(d2, a2);
  float e_ac = -e_ca;
  // (a, b, c): u, v, w = e_bc, e_ca, e_ab; (a, c, d): e_cd, e_da, e_ac.
  float det1 = e_bc + e_ca + e_ab;
  float det2 = e_cd + e_da + e_ac;
  float t1 = sgb_scaled_distance(q, e_bc, e_ca, e_ab, a.z, b.z, c.z) * (1.0 / det1);
  float t2 = sgb_scaled_distance(q, e_cd, e_da, e_ac, a.z, c.z, d.z) * (1.0 / det2);
  bool hit1 = sgb_edges_inside(e_bc, e_ca, e_ab) && det1 != 0.0 && t1 > q.t_min && t1 < t_max;
  float t = hit1 ? t1 : t_max;
  bool hit2 = sgb_edges_inside(e_cd, e_da, e_ac) && det2 != 0.0 && t2 > q.t_min && t2 < t;
  t_max = hit2 ? t2 : t;
  return hit1 || hit2;
}

// The watertight test on a triangle from sgb_bvh_triangle.
bool sgb_bvh_ray_triangle(SgbRayQuery q, BvhTriangle tri, inout float t_max, out vec2 uv) {
#ifdef SGB_BVH_ROTATED_TRIANGLES
  return sgb_ray_rotated_triangle(q, tri.v0.xyz, tri.v1.xyz, tri.v2.xyz, t_max, uv);
#else
  return sgb_ray_triangle(q, tri.v0.xyz, tri.v1.xyz, tri.v2.xyz, t_max, uv);
#endif
}

// The traversal's state between steps. The stack: with full_stack false it lives in registers
// only (`top` and up to 8 below it, shifted on push and pop: a few selects, where shared memory
// costs a load or store lane by lane; an empty entry is SGB_BVH_INVALID, so no depth is counted:
// 3% fewer instructions per iteration), and a push onto a full stack sets `overflow`; with
// full_stack true the entries below `top` go to shared memory (SGB_BVH_MAX_DEPTH) and `sp` counts
// all entries.
struct SgbBvhWalk {
  int sp;  // full_stack only
  uint top;
  uvec4 below0, below1;  // the register stack under `top`, nearest first
  int spilled;           // full_stack: entries in shared memory
  uint cur;              // a child ref (inner node or leaf) to visit next, SGB_BVH_INVALID when none
  uint leaf_first, leaf_end;  // the pending leaf's triangles still to test
  bool overflow;
  bool dropped;  // sgb_bvh_start_on_path let siblings fall off the bottom of a full register stack
};

// Register entry k (0: top), k a constant.
uint sgb_bvh_register_entry(SgbBvhWalk w, const int k) {
  return k == 0 ? w.top : (k <= 4 ? w.below0[max(k - 1, 0)] : w.below1[max(k - 5, 0)]);
}

// True when all SGB_BVH_STACK_REGISTERS register entries are taken (a push would overflow).
bool sgb_bvh_registers_full(SgbBvhWalk w) {
  return sgb_bvh_register_entry(w, SGB_BVH_STACK_REGISTERS - 1) != SGB_BVH_INVALID;
}

bool sgb_bvh_stack_empty(SgbBvhWalk w, const bool full_stack) {
  return full_stack ? w.sp == 0 : w.top == SGB_BVH_INVALID;
}

// A leaf in `cur` becomes the pending one once that is done, or joins it when its triangles
// follow the pending ones (sibling leaves are stored one after the other).
void sgb_bvh_take_leaf(inout SgbBvhWalk w) {
  uint count = w.cur >> SGB_BVH_COUNT_SHIFT;
  if (w.cur != SGB_BVH_INVALID && count > 0u) {
    uint first = w.cur & SGB_BVH_INDEX_MASK;
    bool idle = w.leaf_first >= w.leaf_end;
    if (idle || first == w.leaf_end) {
      w.leaf_first = idle ? first : w.leaf_first;
      w.leaf_end = first + count;
      w.cur = SGB_BVH_INVALID;
    }
  }
}

// One node step: take a waiting leaf, pop when there is nothing to visit, then visit an inner
// node: the nearer child hit goes to `cur`, the farther one onto the stack.
void sgb_bvh_step(SgbRayQuery q, SgbBvhGrid grid, float t_max, const bool full_stack, inout SgbBvhWalk w) {
  sgb_bvh_take_leaf(w);
  if (w.cur == SGB_BVH_INVALID && !sgb_bvh_stack_empty(w, full_stack)) {
    if (!full_stack || w.sp > w.spilled) {
      w.cur = w.top;
      if (!full_stack) {
        w.top = w.below0.x;
        w.below0 = uvec4(w.below0.yzw, w.below1.x);
        w.below1 = uvec4(w.below1.yzw, SGB_BVH_INVALID);
      }
    } else {
      --w.spilled;
      w.cur = sgb_bvh_stack[uint(w.spilled) * SGB_BVH_GROUP_SIZE + gl_LocalInvocationIndex];
    }
    if (full_stack) --w.sp;
  }
  if (w.cur != SGB_BVH_INVALID && (w.cur >> SGB_BVH_COUNT_SHIFT) == 0u && !w.overflow) {
    uvec4 cl = SGB_BVH_NODE_TEXEL(SGB_BVH_HEADER_TEXELS + 2 * int(w.cur));
    uvec4 cr = SGB_BVH_NODE_TEXEL(SGB_BVH_HEADER_TEXELS + 2 * int(w.cur) + 1);
    float t_left, t_right;
    bool hit_left = sgb_ray_child_box(q, grid, cl, t_max, t_left) && cl.w != SGB_BVH_INVALID;
    bool hit_right = sgb_ray_child_box(q, grid, cr, t_max, t_right) && cr.w != SGB_BVH_INVALID;
    if (hit_left && hit_right) {
      if (!full_stack && sgb_bvh_registers_full(w)) {
        w.overflow = true;  // `cur` stays: the node is not visited
      } else {
        bool left_first = t_left <= t_right;
        if (full_stack) {
          if (w.sp > w.spilled) {
            sgb_bvh_stack[uint(w.spilled) * SGB_BVH_GROUP_SIZE + gl_LocalInvocationIndex] = w.top;
            ++w.spilled;
          }
        } else {
          w.below1 = uvec4(w.below0.w, w.below1.xyz);
          w.below0 = uvec4(w.top, w.below0.xyz);
        }
        w.top = left_first ? cr.w : cl.w;
        if (full_stack) ++w.sp;
        w.cur = left_first ? cl.w : cr.w;
      }
    } else {
      w.cur = hit_left ? cl.w : (hit_right ? cr.w : SGB_BVH_INVALID);
    }
  }
}

// True when a child's box (grid units) holds the point p (grid units).
bool sgb_child_contains(uvec4 c, vec3 p) {
  return all(greaterThanEqual(p, sgb_child_lo(c))) && all(lessThanEqual(p, sgb_child_hi(c))) &&
         c.w != SGB_BVH_INVALID;
}

// The first node steps of a ray that starts inside the scene, in a loop of their own. From the
// root down to the deepest box holding the ray's origin, the traversal always takes the child that
// holds the origin (the ray enters it at t = 0, the nearest possible) and pushes its sibling when
// the ray hits that; none of these steps has a leaf to test, yet in the main loop each would carry
// a masked triangle test and share an iteration. Here a step is two fetches, the containment
// tests and one box test. The order of visits is the main loop's, so results are the same. The
// containment depends on the origin only, so rays that share one (a bake vertex's, the camera's)
// run the loop in step. It stops at a node where no child holds the origin (visited next by the
// main loop), at a leaf, or on a stack overflow.
void sgb_bvh_descend(SgbRayQuery q, SgbBvhGrid grid, float t_max, inout SgbBvhWalk w) {
  while (w.cur != SGB_BVH_INVALID && (w.cur >> SGB_BVH_COUNT_SHIFT) == 0u) {
    uvec4 cl = SGB_BVH_NODE_TEXEL(SGB_BVH_HEADER_TEXELS + 2 * int(w.cur));
    uvec4 cr = SGB_BVH_NODE_TEXEL(SGB_BVH_HEADER_TEXELS + 2 * int(w.cur) + 1);
    bool in_left = sgb_child_contains(cl, grid.ray_origin);
    bool in_right = sgb_child_contains(cr, grid.ray_origin);
    if (!in_left && !in_right) break;
    uvec4 other = in_left ? cr : cl;
    float t_other;
    if (other.w != SGB_BVH_INVALID && sgb_ray_child_box(q, grid, other, t_max, t_other)) {
      if (sgb_bvh_registers_full(w)) {
        w.overflow = true;
        break;
      }
      // The push is written out here and in sgb_bvh_step: as a function with inout fields, called
      // inside this masked `if`, it cost the loop 22 more instructions (JIT code read back).
      w.below1 = uvec4(w.below0.w, w.below1.xyz);
      w.below0 = uvec4(w.top, w.below0.xyz);
      w.top = other.w;
    }
    w.cur = in_left ? cl.w : cr.w;
  }
}

#ifdef SGB_BVH_ORIGIN_PATHS
// sgb_bvh_descend's steps for a ray whose origin's path was computed ahead (on the host: the
// including shader declares `uniform usamplerBuffer bvh_origin_paths`, layout in shared/bvh.h):
// the siblings met on the way down from the root to the deepest box holding the origin, in the
// order the descent meets them, and that deepest node. Each sibling the ray hits is pushed, as the
// descent does; the path itself depends on the origin only, so the containment tests and the
// fetches of the nodes on it are done once per origin instead of once per ray.
// `mask`: bit k set when record k may be hit (bake-tile-masks drops the records a tile's rays
// cannot meet); the others are skipped. `mode` (SGB_BVH_PATH_*): with DROP_OLDEST, a push onto a
// full register stack lets its bottom entry fall off (the shallowest sibling so far, which would be
// visited last) and sets `dropped`, instead of `overflow`: the rest of the traversal is unchanged
// and the caller traces the dropped siblings later (sgb_bvh_dropped_records names them). With
// SIBLINGS_ONLY the deepest node is not visited (it was, by that earlier traversal).
// Record masks: lib/bvh_records.glsl.
#define SGB_BVH_PATH_DROP_OLDEST 1u
#define SGB_BVH_PATH_SIBLINGS_ONLY 2u
void sgb_bvh_start_on_path(SgbRayQuery q, SgbBvhGrid grid, float t_max, uint path, uvec2 mask, uint mode, inout SgbBvhWalk w) {
  uvec4 head = SGB_BVH_PATH_TEXEL(int(path));
  uvec2 m = sgb_bvh_path_records(head, mask);
  while ((m.x | m.y) != 0u) {
    uint k = sgb_bvh_take_lowest_record(m);
    uvec4 other = SGB_BVH_PATH_TEXEL(int(head.x + k));
    float t_other;
    if (sgb_ray_child_box(q, grid, other, t_max, t_other)) {
      if (sgb_bvh_registers_full(w)) {
        if ((mode & SGB_BVH_PATH_DROP_OLDEST) == 0u) {
          w.overflow = true;
          break;
        }
        w.dropped = true;
      }
      // Written out as in sgb_bvh_descend.
      w.below1 = uvec4(w.below0.w, w.below1.xyz);
      w.below0 = uvec4(w.top, w.below0.xyz);
      w.top = other.w;
    }
  }
  w.cur = (mode & SGB_BVH_PATH_SIBLINGS_ONLY) != 0u ? SGB_BVH_INVALID : head.z;
}

// The records that sgb_bvh_start_on_path with DROP_OLDEST let fall off for this ray (it must be
// called with the same mask and the t_max it started from): of the records whose box the ray
// hits, all but the last SGB_BVH_STACK_REGISTERS.
uvec2 sgb_bvh_dropped_records(SgbRayQuery q, SgbBvhGrid grid, float t_max, uint path, uvec2 mask) {
  uvec4 head = SGB_BVH_PATH_TEXEL(int(path));
  uvec2 m = sgb_bvh_path_records(head, mask);
  uvec2 hits = uvec2(0u);
  while ((m.x | m.y) != 0u) {
    uint k = sgb_bvh_take_lowest_record(m);
    float t_other;
    if (sgb_ray_child_box(q, grid, SGB_BVH_PATH_TEXEL(int(head.x + k)), t_max, t_other)) sgb_bvh_set_record(hits, k);
  }
  int drop = bitCount(hits.x) + bitCount(hits.y) - SGB_BVH_STACK_REGISTERS;
  uvec2 dropped = uvec2(0u);
  for (; drop > 0; --drop) sgb_bvh_set_record(dropped, sgb_bvh_take_lowest_record(hits));  // the first pushed
  return dropped;
}
#endif

// The traversal loop. Every iteration does two node steps and one triangle test:
// lavapipe runs both sides of every `if` and at least one iteration of every loop (NOTES.md,
// issue 7), so a loop over a leaf's triangles inside the node loop cost two triangle tests per
// node step, mostly masked off. Here a hit leaf waits in `cur` until the pending leaf is done and
// then becomes the pending leaf, whose triangles are tested one per iteration alongside the node
// steps. full_stack is a constant at every call, so the other variant's code is folded away.
uint sgb_trace_loop(SgbRayQuery q, inout float t_max, out vec2 hit_uv, uint ignore_triangle, bool any_hit,
                    bool descend_to_origin, int origin_path, uvec2 path_mask, uint path_mode, const bool full_stack,
                    out bool overflow, out bool dropped) {
  SgbBvhWalk w;
  w.sp = 0;
  w.top = SGB_BVH_INVALID;
  w.below0 = uvec4(SGB_BVH_INVALID);
  w.below1 = uvec4(SGB_BVH_INVALID);
  w.spilled = 0;
  w.cur = 0u;  // the root, inner node 0
  w.leaf_first = 0u;
  w.leaf_end = 0u;
  w.overflow = false;
  w.dropped = false;
  uint hit_triangle = SGB_BVH_INVALID;
  hit_uv = vec2(0.0);
  SgbBvhGrid grid = sgb_bvh_grid(q);
  if (!full_stack && descend_to_origin) sgb_bvh_descend(q, grid, t_max, w);
#ifdef SGB_BVH_ORIGIN_PATHS
  if (!full_stack && origin_path >= 0) sgb_bvh_start_on_path(q, grid, t_max, uint(origin_path), path_mask, path_mode, w);
#endif
  while (true) {
    // One triangle of the pending leaf.
    if (w.leaf_first < w.leaf_end) {
      BvhTriangle tri = sgb_bvh_triangle(q, w.leaf_first);
      if (SGB_BVH_TRIANGLE_PAIRS) {
        if (sgb_bvh_ray_pair(q, tri, t_max)) hit_triangle = w.leaf_first;
      } else {
        uint id = floatBitsToUint(tri.v0.w);
        vec2 uv;
        if (id != ignore_triangle && sgb_bvh_ray_triangle(q, tri, t_max, uv)) {
          hit_triangle = id;
          hit_uv = uv;
        }
      }
      ++w.leaf_first;
    }
    if (any_hit && hit_triangle != SGB_BVH_INVALID) break;
    sgb_bvh_step(q, grid, t_max, full_stack, w);
    // A second step (three were slower: more rays wait on their pending leaf). The full-stack loop
    // runs one masked iteration for rays that never overflow: one step keeps it short.
    if (!full_stack) sgb_bvh_step(q, grid, t_max, full_stack, w);
    sgb_bvh_take_leaf(w);
    if (w.overflow) break;
    if (w.cur == SGB_BVH_INVALID && sgb_bvh_stack_empty(w, full_stack) && w.leaf_first >= w.leaf_end) break;
  }
  overflow = w.overflow;
  dropped = w.dropped;
  return hit_triangle;
}

// Closest hit (any_hit == false) or the first hit found (any_hit == true, for shadow and
// visibility rays) with t in (t_min, t_max). On a hit, t_max is its distance; returns the triangle
// id or SGB_BVH_INVALID. descend_to_origin: the first steps down to the ray's origin run in a loop
// of their own (sgb_bvh_descend), worth it for rays that start inside the scene and share their
// origin with the rest of their subgroup (the bake's); the result is the same either way.
//
// The register stack holds 9 entries, enough for almost every ray (on the paper scene's bake
// rays 0.15% need more). A ray that overflows it is traced again with the full stack, from the
// root but with the t_max found so far; when no lane overflows, that second loop costs one masked
// iteration.
uint sgb_trace_ex(SgbRayQuery q, inout float t_max, out vec2 hit_uv, uint ignore_triangle, bool any_hit,
                  bool descend_to_origin) {
  bool overflow, unused_dropped;
  uint hit_triangle = sgb_trace_loop(q, t_max, hit_uv, ignore_triangle, any_hit, descend_to_origin, -1, uvec2(0u), 0u,
                                     false, overflow, unused_dropped);
  if (overflow) {
    vec2 uv;
    bool unused, unused_dropped;
    uint again = sgb_trace_loop(q, t_max, uv, ignore_triangle, any_hit, false, -1, uvec2(0u), 0u, true, unused, unused_dropped);
    if (again != SGB_BVH_INVALID) {
      hit_triangle = again;
      hit_uv = uv;
    }
  }
  return hit_triangle;
}

uint sgb_trace(SgbRayQuery q, inout float t_max, out vec2 hit_uv, uint ignore_triangle, bool any_hit) {
  return sgb_trace_ex(q, t_max, hit_uv, ignore_triangle, any_hit, false);
}

#endif

