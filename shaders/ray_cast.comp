#version 460
// ray-cast: one ray per invocation through the BVH; closest or any hit. Rays that belong together
// (a pixel tile, a cube-map face) should be adjacent in the buffer: neighbours run in lockstep.
#extension GL_GOOGLE_include_directive : require

#include "shared/ray_cast.h"

layout(local_size_x = SGB_RAY_CAST_GROUP) in;

layout(binding = SGB_RAY_CAST_BINDING_NODES) uniform usamplerBuffer bvh_node_texels;
layout(binding = SGB_RAY_CAST_BINDING_TRIANGLES) uniform samplerBuffer bvh_triangle_texels;
layout(std430, binding = SGB_RAY_CAST_BINDING_RAYS) readonly buffer Rays { Ray rays[]; };
layout(std430, binding = SGB_RAY_CAST_BINDING_HITS) writeonly buffer Hits { RayHit hits[]; };
layout(push_constant, std430) uniform Params { RayCastParams params; };

// The register stack's size (tests lower it to exercise the full-stack path).
layout(constant_id = 0) const int kStackRegisters = SGB_BVH_REGISTER_ENTRIES;
// sgb_trace_ex's descend_to_origin (tests trace with and without).
layout(constant_id = 1) const bool kDescendToOrigin = false;
#define SGB_BVH_STACK_REGISTERS kStackRegisters
#define SGB_BVH_GROUP_SIZE SGB_RAY_CAST_GROUP
#include "lib/bvh.glsl"

void main() {
  // 2D grid of groups: more than 65535 groups of rays fit in one dispatch.
  uint i = (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * SGB_RAY_CAST_GROUP + gl_LocalInvocationID.x;
  if (i >= params.ray_count) return;
  Ray ray = rays[i];
  SgbRayQuery q = sgb_make_ray_query(ray.origin_tmin.xyz, ray.direction_tmax.xyz, ray.origin_tmin.w);
  float t = ray.direction_tmax.w;
  vec2 uv;
  bool any_hit = params.mode == SGB_RAY_CAST_ANY;
  uint tri = sgb_trace_ex(q, t, uv, params.ignore_triangle, any_hit, kDescendToOrigin);
  hits[i] = RayHit(t, uv.x, uv.y, tri);
}
