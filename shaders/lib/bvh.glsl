// BVH traversal (layout: shared/bvh.h). The including shader declares, before including this file,
//   uniform usamplerBuffer bvh_node_texels;  uniform samplerBuffer bvh_triangle_texels;
// and defines SGB_BVH_GROUP_SIZE (invocations per work group). No recursion: an explicit stack of
// SGB_BVH_MAX_DEPTH entries per invocation, in shared memory: lavapipe spills a private array that
// is indexed dynamically, and a shared one made the traversal 1.5x faster (measured on the paper
// scene, bench_rays); keeping the top entry in a register gained another ~10%.
//
// Robustness:
// - Triangles: the watertight test of Woop, Benthin and Wald (JCGT 2013): vertices are sheared into
//   the ray's space (largest direction axis as z), and the 2D edge functions are computed `precise`
//   (no FMA contraction), so an edge shared by two triangles gives exactly opposite values in both:
//   a ray through an edge or a vertex hits at least one of its triangles. Both faces count.
// - Boxes: the slab test with the far distance scaled by 1 + 2 gamma(3) (Ize, JCGT 2013), so that
//   rounding never culls a box the ray touches; zero direction components are replaced by tiny ones
//   of the same sign instead of producing NaN from 0 * inf.
// - Rays that start on a surface: the caller offsets the origin (sgb_offset_ray_origin) and may name
//   the triangle it starts on (ignore_triangle), which is then never reported.
#ifndef SGB_LIB_BVH_GLSL
#define SGB_LIB_BVH_GLSL

// Entry k of invocation i at [k * group size + i]: neighbouring invocations touch neighbouring words.
shared uint sgb_bvh_stack[SGB_BVH_MAX_DEPTH * SGB_BVH_GROUP_SIZE];

struct SgbRayQuery {
  vec3 origin;
  vec3 direction;
  vec3 inv_direction;
  ivec3 axes;     // kx, ky, kz of the watertight test (kz: the direction's largest axis)
  vec3 shear;     // Sx, Sy, Sz
  float t_min;
};

SgbRayQuery sgb_make_ray_query(vec3 origin, vec3 direction, float t_min) {
  SgbRayQuery q;
  q.origin = origin;
  q.direction = direction;
  q.t_min = t_min;
  vec3 tiny = vec3(direction.x < 0.0 ? -1e-30 : 1e-30, direction.y < 0.0 ? -1e-30 : 1e-30,
                   direction.z < 0.0 ? -1e-30 : 1e-30);
  vec3 safe = mix(direction, tiny, lessThan(abs(direction), vec3(1e-30)));
  q.inv_direction = 1.0 / safe;
  vec3 a = abs(direction);
  int kz = a.x > a.y ? (a.x > a.z ? 0 : 2) : (a.y > a.z ? 1 : 2);
  int kx = kz == 2 ? 0 : kz + 1;
  int ky = kx == 2 ? 0 : kx + 1;
  if (direction[kz] < 0.0) { int tmp = kx; kx = ky; ky = tmp; }  // keep the winding
  q.axes = ivec3(kx, ky, kz);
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

// Entry distance of the ray into [lo, hi] if it enters before t_max, else a negative-free miss.
bool sgb_ray_box(SgbRayQuery q, vec3 lo, vec3 hi, float t_max, out float t_enter) {
  vec3 t0 = (lo - q.origin) * q.inv_direction;
  vec3 t1 = (hi - q.origin) * q.inv_direction;
  vec3 tn = min(t0, t1);
  vec3 tf = max(t0, t1);
  float enter = max(max(tn.x, tn.y), max(tn.z, q.t_min));
  float leave = min(min(tf.x, tf.y), min(tf.z, t_max)) * 1.0000003576;  // 1 + 2 gamma(3)
  t_enter = enter;
  return enter <= leave;
}

// Woop et al.'s test. On a hit closer than t_max, updates t_max and returns the barycentrics of
// v1 and v2 in uv (Embree's u, v).
bool sgb_ray_triangle(SgbRayQuery q, vec3 v0, vec3 v1, vec3 v2, inout float t_max, out vec2 uv) {
  precise vec3 a = v0 - q.origin;
  precise vec3 b = v1 - q.origin;
  precise vec3 c = v2 - q.origin;
  int kx = q.axes.x, ky = q.axes.y, kz = q.axes.z;
  precise float ax = a[kx] - q.shear.x * a[kz];
  precise float ay = a[ky] - q.shear.y * a[kz];
  precise float bx = b[kx] - q.shear.x * b[kz];
  precise float by = b[ky] - q.shear.y * b[kz];
  precise float cx = c[kx] - q.shear.x * c[kz];
  precise float cy = c[ky] - q.shear.y * c[kz];
  precise float u = cx * by - cy * bx;
  precise float v = ax * cy - ay * cx;
  precise float w = bx * ay - by * ax;
  uv = vec2(0.0);
  if ((u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0)) return false;
  float det = u + v + w;
  if (det == 0.0) return false;
  float az = q.shear.z * a[kz];
  float bz = q.shear.z * b[kz];
  float cz = q.shear.z * c[kz];
  float t_scaled = u * az + v * bz + w * cz;
  float inv_det = 1.0 / det;
  float t = t_scaled * inv_det;
  if (!(t > q.t_min && t < t_max)) return false;
  t_max = t;
  uv = vec2(v, w) * inv_det;
  return true;
}

struct SgbBvhGrid {
  vec3 origin;
  vec3 scale;
};

SgbBvhGrid sgb_bvh_grid() {
  SgbBvhGrid g;
  g.origin = uintBitsToFloat(texelFetch(bvh_node_texels, 0).xyz);
  g.scale = uintBitsToFloat(texelFetch(bvh_node_texels, 1).xyz);
  return g;
}

// A child's box, decoded from the 16-bit grid.
void sgb_bvh_child_box(SgbBvhGrid g, uvec4 c, out vec3 lo, out vec3 hi) {
  lo = g.origin + vec3(uvec3(c.x & 0xFFFFu, c.x >> 16, c.y & 0xFFFFu)) * g.scale;
  hi = g.origin + vec3(uvec3(c.y >> 16, c.z & 0xFFFFu, c.z >> 16)) * g.scale;
}

BvhTriangle sgb_bvh_triangle(uint i) {
  int b = int(i) * 3;
  return BvhTriangle(texelFetch(bvh_triangle_texels, b), texelFetch(bvh_triangle_texels, b + 1),
                     texelFetch(bvh_triangle_texels, b + 2));
}

// Tests a leaf's triangles; returns true when one of them became the closest hit.
bool sgb_bvh_leaf(SgbRayQuery q, uint first, uint count, uint ignore_triangle, inout float t_max, inout uint hit_triangle,
                  inout vec2 hit_uv) {
  bool found = false;
  for (uint i = first; i < first + count; ++i) {
    BvhTriangle tri = sgb_bvh_triangle(i);
    uint id = floatBitsToUint(tri.v0.w);
    vec2 uv;
    if (id != ignore_triangle && sgb_ray_triangle(q, tri.v0.xyz, tri.v1.xyz, tri.v2.xyz, t_max, uv)) {
      hit_triangle = id;
      hit_uv = uv;
      found = true;
    }
  }
  return found;
}

// Closest hit (any_hit == false) or the first hit found (any_hit == true, for shadow and
// visibility rays) with t in (t_min, t_max). On a hit, t_max is its distance; returns the triangle
// id or SGB_BVH_INVALID.
uint sgb_trace(SgbRayQuery q, inout float t_max, out vec2 hit_uv, uint ignore_triangle, bool any_hit) {
  int sp = 0;
  // The top of the stack stays in a register (`top`, valid when sp > spilled): a pop right after
  // a push never touches shared memory.
  uint top = 0u;
  int spilled = 0;
  uint node = 0u;
  uint hit_triangle = SGB_BVH_INVALID;
  hit_uv = vec2(0.0);
  SgbBvhGrid grid = sgb_bvh_grid();
  while (true) {
    uvec4 cl = texelFetch(bvh_node_texels, SGB_BVH_HEADER_TEXELS + 2 * int(node));
    uvec4 cr = texelFetch(bvh_node_texels, SGB_BVH_HEADER_TEXELS + 2 * int(node) + 1);
    vec3 lo, hi;
    float t_left, t_right;
    sgb_bvh_child_box(grid, cl, lo, hi);
    bool hit_left = sgb_ray_box(q, lo, hi, t_max, t_left) && cl.w != SGB_BVH_INVALID;
    sgb_bvh_child_box(grid, cr, lo, hi);
    bool hit_right = sgb_ray_box(q, lo, hi, t_max, t_right) && cr.w != SGB_BVH_INVALID;
    uint left_ref = cl.w & SGB_BVH_INDEX_MASK, left_count = cl.w >> SGB_BVH_COUNT_SHIFT;
    uint right_ref = cr.w & SGB_BVH_INDEX_MASK, right_count = cr.w >> SGB_BVH_COUNT_SHIFT;
    if (hit_left && left_count > 0u) {
      sgb_bvh_leaf(q, left_ref, left_count, ignore_triangle, t_max, hit_triangle, hit_uv);
      hit_left = false;
    }
    if (hit_right && right_count > 0u) {
      sgb_bvh_leaf(q, right_ref, right_count, ignore_triangle, t_max, hit_triangle, hit_uv);
      hit_right = false;
    }
    if (any_hit && hit_triangle != SGB_BVH_INVALID) break;
    if (hit_left && hit_right) {
      bool left_first = t_left <= t_right;
      if (sp > spilled) {
        sgb_bvh_stack[uint(spilled) * SGB_BVH_GROUP_SIZE + gl_LocalInvocationIndex] = top;
        ++spilled;
      }
      top = left_first ? right_ref : left_ref;
      ++sp;
      node = left_first ? left_ref : right_ref;
    } else if (hit_left) {
      node = left_ref;
    } else if (hit_right) {
      node = right_ref;
    } else {
      if (sp == 0) break;
      if (sp > spilled) {
        node = top;
      } else {
        --spilled;
        node = sgb_bvh_stack[uint(spilled) * SGB_BVH_GROUP_SIZE + gl_LocalInvocationIndex];
      }
      --sp;
    }
  }
  return hit_triangle;
}

#endif

