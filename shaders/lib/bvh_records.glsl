// What a BVH child texel holds (shared/bvh.h) and the record masks of origin paths, for the
// traversal (lib/bvh.glsl) and for bake-tile-masks, which reads child boxes without tracing.
#ifndef SGB_LIB_BVH_RECORDS_GLSL
#define SGB_LIB_BVH_RECORDS_GLSL

// A child's box corners in grid units (16-bit coordinates, shared/bvh.h).
vec3 sgb_child_lo(uvec4 c) { return vec3(uvec3(c.x & 0xFFFFu, c.x >> 16, c.y & 0xFFFFu)); }
vec3 sgb_child_hi(uvec4 c) { return vec3(uvec3(c.y >> 16, c.z & 0xFFFFu, c.z >> 16)); }

// A direction whose zero components are replaced by tiny ones of the same sign, so that slab
// tests divide without producing NaN from 0 * inf.
vec3 sgb_safe_direction(vec3 d) {
  vec3 tiny = vec3(d.x < 0.0 ? -1e-30 : 1e-30, d.y < 0.0 ? -1e-30 : 1e-30, d.z < 0.0 ? -1e-30 : 1e-30);
  return mix(d, tiny, lessThan(abs(d), vec3(1e-30)));
}

// Record masks of an origin path (at most 64 records): record k is bit k % 32 of component k / 32.
uvec2 sgb_bvh_path_records(uvec4 head, uvec2 mask) {  // the bits of `mask` that name records of the path
  return mask & uvec2(head.y >= 32u ? ~0u : (1u << head.y) - 1u,
                      head.y >= 64u ? ~0u : (head.y > 32u ? (1u << (head.y - 32u)) - 1u : 0u));
}
uint sgb_bvh_take_lowest_record(inout uvec2 m) {  // clears and returns the lowest set bit (m != 0)
  uint k = m.x != 0u ? uint(findLSB(m.x)) : 32u + uint(findLSB(m.y));
  if (m.x != 0u)
    m.x &= m.x - 1u;
  else
    m.y &= m.y - 1u;
  return k;
}
void sgb_bvh_set_record(inout uvec2 m, uint k) {
  if (k < 32u)
    m.x |= 1u << k;
  else
    m.y |= 1u << (k - 32u);
}

#endif
