#version 460
// bake-maps: per-vertex hemisphere distance maps (issue 5, METHOD.md sections 1 and 3). Group
// (tile, vertex): 8 x 8 texels of one vertex's map, traced from the vertex's bake origin (the
// vertex moved off its surface: bake/cpu_bake.h), in the vertex frame of shared/hemisphere.h; each texel gets s / (s + d), 0 for a miss.
#extension GL_GOOGLE_include_directive : require

#include "shared/bake_maps.h"
#include "shared/hemisphere.h"

layout(local_size_x = SGB_BAKE_MAPS_TILE, local_size_y = SGB_BAKE_MAPS_TILE) in;

layout(binding = SGB_BAKE_MAPS_BINDING_NODES) uniform usamplerBuffer bvh_node_texels;
layout(binding = SGB_BAKE_MAPS_BINDING_TRIANGLES) uniform samplerBuffer bvh_triangle_texels;
layout(std430, binding = SGB_BAKE_MAPS_BINDING_VERTICES) readonly buffer Vertices { SceneVertex vertices[]; };
layout(std430, binding = SGB_BAKE_MAPS_BINDING_MAPS) writeonly buffer Maps { float maps[]; };
layout(push_constant, std430) uniform Params { BakeMapsParams params; };

#define SGB_BVH_GROUP_SIZE SGB_BAKE_MAPS_GROUP
#include "lib/bvh.glsl"

void main() {
  uint row = gl_WorkGroupID.y;
  if (row >= params.vertex_count) return;
  uint tile = gl_WorkGroupID.x;
  uint i = (tile % params.tiles_per_side) * SGB_BAKE_MAPS_TILE + gl_LocalInvocationID.x;
  uint j = (tile / params.tiles_per_side) * SGB_BAKE_MAPS_TILE + gl_LocalInvocationID.y;
  // Every invocation reaches sgb_trace (its shared stack is per invocation); out-of-map texels
  // trace a zero-length ray and write nothing.
  bool inside = i < params.resolution && j < params.resolution;
  SceneVertex v = vertices[params.first_vertex + row];
  vec3 n = v.normal.xyz;
  float r = float(params.resolution);
  vec3 d = sgb_vertex_frame(n) * sgb_hemisphere_direction(vec2((float(i) + 0.5f) / r, (float(j) + 0.5f) / r));
  vec3 origin = v.position.xyz;  // bake_origins: already off the surface
  SgbRayQuery q = sgb_make_ray_query(origin, d, 0.0);
  float t = inside ? 1.0 / 0.0 : 0.0;
  vec2 uv;
  uint tri = sgb_trace_ex(q, t, uv, SGB_BVH_INVALID, false, true);  // all of a group's rays start at one vertex
  if (!inside) return;
  uint texels = params.resolution * params.resolution;
  maps[row * texels + j * params.resolution + i] =
      tri == SGB_BVH_INVALID ? 0.0 : sgb_encode_distance(t, params.distance_scale);
}
