#version 460
// bake-tile-masks: for each mask tile of each vertex's map (the 4 x 2 rays of one SIMD vector of
// bake-maps on lavapipe: shared/bake_maps.h), which of the vertex's origin-path records
// (shared/bvh.h) any of the tile's rays may hit. The tile's directions lie in a cone (its axis and
// half-angle, from the host: BakeTileCone); a record whose box that cone misses is skipped by all
// of the tile's rays, which would each have box-tested it (sgb_bvh_start_on_path). On paper-scene
// vertices at R 128 a path has 12.7 records, a tile's rays meet 2.8 of them and the cone keeps 6.3
// (BakeMapsTest.TileMasksKeepEveryRecordATilesRaysMeet at R 128). Both tests are conservative: a
// record is dropped only when no ray of the cone can meet its box.
#extension GL_GOOGLE_include_directive : require

#include "shared/bake_maps.h"
#include "shared/hemisphere.h"
#include "lib/bvh_records.glsl"

layout(local_size_x = SGB_BAKE_TILE_MASKS_GROUP) in;

layout(binding = SGB_BAKE_TILE_MASKS_BINDING_NODES) uniform usamplerBuffer bvh_node_texels;
layout(binding = SGB_BAKE_TILE_MASKS_BINDING_VERTICES) uniform samplerBuffer vertex_texels;
layout(binding = SGB_BAKE_TILE_MASKS_BINDING_PATHS) uniform usamplerBuffer bvh_origin_paths;
layout(binding = SGB_BAKE_TILE_MASKS_BINDING_CONES) uniform samplerBuffer tile_cones;
layout(std430, binding = SGB_BAKE_TILE_MASKS_BINDING_MASKS) writeonly buffer Masks { uvec2 masks[]; };
layout(push_constant, std430) uniform Params { BakeMapsParams params; };

// May a ray from o in a direction within the cone (axis, cos_h, sin_h) meet the box [lo, hi]?
bool cone_meets_box(vec3 o, vec3 axis, float cos_h, float sin_h, vec3 lo, vec3 hi) {
  // The box's bounding sphere, seen from o.
  vec3 centre = 0.5 * (lo + hi);
  float radius = 0.5 * length(hi - lo) * 1.0001 + 1e-30;
  vec3 oc = centre - o;
  float dist = length(oc);
  if (dist <= radius) return true;
  float sin_s = radius / dist, cos_s = sqrt(max(1.0 - sin_s * sin_s, 0.0));
  // The angle to the centre is at most h + s (h + s < pi here: h is a few degrees).
  if (dot(oc, axis) < (cos_h * cos_s - sin_h * sin_s - 1e-4) * dist) return false;
  // A point of the box that a ray of the cone reaches at distance t <= far lies within
  // t sin(h) <= far sin(h) of the axis, ahead of o: so the axis ray meets the box grown by that.
  float far = length(max(abs(lo - o), abs(hi - o)));
  float grow = far * sin_h * 1.01 + 1e-6 * far;
  vec3 inv = 1.0 / sgb_safe_direction(axis);
  vec3 t0 = (lo - grow - o) * inv, t1 = (hi + grow - o) * inv;
  vec3 tn = min(t0, t1), tf = max(t0, t1);
  float enter = max(max(tn.x, tn.y), max(tn.z, 0.0));
  float leave = min(min(tf.x, tf.y), tf.z);
  return enter <= leave * 1.0001 + 1e-6 * far;
}

void main() {
  uint tiles = SGB_BAKE_MASK_TILES_X(params.resolution) * SGB_BAKE_MASK_TILES_Y(params.resolution);
  uint tile = gl_GlobalInvocationID.x;
  uint row = gl_WorkGroupID.y;
  if (tile >= tiles || row >= params.vertex_count) return;
  int vertex = int(params.first_vertex + row);
  vec3 o = texelFetch(vertex_texels, 2 * vertex).xyz;
  vec3 n = texelFetch(vertex_texels, 2 * vertex + 1).xyz;
  vec4 cone = texelFetch(tile_cones, int(tile));
  vec3 axis = sgb_vertex_frame(n) * cone.xyz;
  float cos_h = cone.w, sin_h = sqrt(max(1.0 - cos_h * cos_h, 0.0));
  vec3 grid_origin = uintBitsToFloat(texelFetch(bvh_node_texels, 0).xyz);
  vec3 grid_scale = uintBitsToFloat(texelFetch(bvh_node_texels, 1).xyz);
  uvec4 head = texelFetch(bvh_origin_paths, vertex);
  uvec2 mask = uvec2(0u);
  for (uint k = 0u; k < head.y; ++k) {
    uvec4 c = texelFetch(bvh_origin_paths, int(head.x + k));
    vec3 lo = grid_origin + sgb_child_lo(c) * grid_scale, hi = grid_origin + sgb_child_hi(c) * grid_scale;
    if (cone_meets_box(o, axis, cos_h, sin_h, lo, hi)) sgb_bvh_set_record(mask, k);
  }
  masks[row * tiles + tile] = mask;
}
