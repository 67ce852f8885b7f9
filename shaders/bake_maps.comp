#version 460
// bake-maps: per-vertex hemisphere distance maps (issue 5, METHOD.md sections 1 and 3). Group
// (tile, vertex): 8 x 8 texels of one vertex's map, traced from the vertex's bake origin (the
// vertex moved off its surface: bake/cpu_bake.h), in the vertex frame of shared/hemisphere.h; each
// texel gets s / (s + d), 0 for a miss.
//
// Two variants (constant kRetrace). The trace keeps the traversal stack in registers only
// (lib/bvh.glsl), 9 entries. A ray whose origin path has more siblings in its way than that lets
// the shallowest fall off (SGB_BVH_PATH_DROP_OLDEST: 0.8% of the paper scene's rays), finishes the
// rest, stores -t_max so far in its texel and appends the texel to the retrace list, flagged
// kDroppedSiblings; a ray that overflows in the traversal proper (0.3%) stops there and is listed
// unflagged. The retrace walks the list: a flagged ray traces just its dropped siblings from its
// t_max, which culls most of them, with the register stack; the others, and any that overflow
// again, are traced from the root with the full stack (shared memory). Traced inline in the trace,
// as sgb_trace_ex does, the full-stack loop would run one masked iteration for every row of 8 rays
// (lavapipe runs a loop's body at least once): 5% of the bake's time.
#extension GL_GOOGLE_include_directive : require

#include "shared/bake_maps.h"
#include "shared/hemisphere.h"

layout(local_size_x = SGB_BAKE_MAPS_TILE, local_size_y = SGB_BAKE_MAPS_TILE) in;

layout(constant_id = 0) const bool kRetrace = false;
// The BVH's leaves hold triangle pairs (BvhBuildOptions::triangle_pairs) and the triangle table is
// bvh_rotated_triangle_pairs: lib/bvh.glsl.
layout(constant_id = 1) const bool kTrianglePairs = false;

// The BVH's tables as storage texel buffers: on lavapipe an image load is inline code (8 loads and
// a transpose), where a texel fetch of a 128-bit format is a called function around which the
// traversal loop's live registers are spilled (the loop: 1012 instructions an iteration against
// 914 plus seven calls of ~48; 4% faster).
layout(binding = SGB_BAKE_MAPS_BINDING_NODES, rgba32ui) uniform readonly restrict uimageBuffer bvh_node_image;
layout(binding = SGB_BAKE_MAPS_BINDING_TRIANGLES, rgba32f) uniform readonly restrict imageBuffer bvh_triangle_image;
#define SGB_BVH_NODE_TEXEL(i) imageLoad(bvh_node_image, i)
#define SGB_BVH_TRIANGLE_TEXEL(i) imageLoad(bvh_triangle_image, i)
#define SGB_BVH_PATH_TEXEL(i) imageLoad(bvh_path_image, i)
// Texel 2i: vertex i's ray origin, 2i + 1 its normal (an image load: a storage buffer's load is a
// loop over the lanes on lavapipe, even at an address they share).
layout(binding = SGB_BAKE_MAPS_BINDING_VERTICES, rgba32f) uniform readonly restrict imageBuffer vertex_image;
layout(std430, binding = SGB_BAKE_MAPS_BINDING_MAPS) buffer Maps { float maps[]; };
layout(binding = SGB_BAKE_MAPS_BINDING_PATHS, rgba32ui) uniform readonly restrict uimageBuffer bvh_path_image;
layout(std430, binding = SGB_BAKE_MAPS_BINDING_RETRACE) buffer Retrace {
  uint retrace_count;
  uint retrace_pad[3];
  uint retrace_texels[];  // batch texel index: row * R^2 + j * R + i
};
layout(std430, binding = SGB_BAKE_MAPS_BINDING_MASKS) readonly buffer Masks { uvec2 tile_masks[]; };  // bake-tile-masks
layout(push_constant, std430) uniform Params { BakeMapsParams params; };

const uint kDroppedSiblings = 0x80000000u;  // retrace list entry: texel | this flag

#define SGB_BVH_GROUP_SIZE SGB_BAKE_MAPS_GROUP
#define SGB_BVH_ORIGIN_PATHS
#define SGB_BVH_ROTATED_TRIANGLES  // the triangle table: bvh_rotated_triangles (BakeMapsTables)
#define SGB_BVH_TRIANGLE_PAIRS kTrianglePairs  // or bvh_rotated_triangle_pairs
#include "lib/bvh.glsl"

SgbRayQuery texel_ray(int vertex, uint i, uint j) {
  vec3 n = imageLoad(vertex_image, 2 * vertex + 1).xyz;
  float r = float(params.resolution);
  vec3 d = sgb_vertex_frame(n) * sgb_hemisphere_direction(vec2((float(i) + 0.5f) / r, (float(j) + 0.5f) / r));
  vec3 origin = imageLoad(vertex_image, 2 * vertex).xyz;  // bake_origins: already off the surface
  return sgb_make_ray_query(origin, d, 0.0);
}

// The path records that texel (i, j)'s mask tile may meet (bake-tile-masks).
uvec2 tile_mask(uint row, uint i, uint j) {
  uint tiles_x = SGB_BAKE_MASK_TILES_X(params.resolution);
  uint tiles = tiles_x * SGB_BAKE_MASK_TILES_Y(params.resolution);
  return tile_masks[row * tiles + (j / SGB_BAKE_MASK_TILE_H) * tiles_x + i / SGB_BAKE_MASK_TILE_W];
}

// The map's value for a finished trace: t is still infinite for a miss.
float map_value(float t) { return isinf(t) ? 0.0 : sgb_encode_distance(t, params.distance_scale); }

void trace() {
  uint row = gl_WorkGroupID.y;
  if (row >= params.vertex_count) return;
  uint tile = gl_WorkGroupID.x;
  // The 8 invocations that lavapipe runs as one SIMD vector (consecutive x) trace a 4 x 2 block of
  // texels, not a row of 8: closer directions, fewer loop iterations waiting on the slowest lane
  // (21.1 against 21.9 per vector on the paper scene).
  uint lane = gl_LocalInvocationID.x, simd_row = gl_LocalInvocationID.y;
  uint i = (tile % params.tiles_per_side) * SGB_BAKE_MAPS_TILE + (simd_row & 1u) * 4u + (lane & 3u);
  uint j = (tile / params.tiles_per_side) * SGB_BAKE_MAPS_TILE + (simd_row >> 1) * 2u + (lane >> 2);
  if (i >= params.resolution || j >= params.resolution) return;  // out of the map (R not a multiple of 8)
  int vertex = int(params.first_vertex + row);
  SgbRayQuery q = texel_ray(vertex, i, j);
  float t = 1.0 / 0.0;
  vec2 uv;
  bool overflow, dropped;
  // All of a group's rays start at one vertex: its path down the tree was computed once. The hit
  // is told by t, not by the triangle id: one register fewer in the traversal loop.
  sgb_trace_loop(q, t, uv, SGB_BVH_INVALID, false, false, vertex, tile_mask(row, i, j), SGB_BVH_PATH_DROP_OLDEST, false,
                 overflow, dropped);
  uint texel = row * params.resolution * params.resolution + j * params.resolution + i;
  if (overflow || dropped) {
    retrace_texels[atomicAdd(retrace_count, 1u)] = texel | (overflow ? 0u : kDroppedSiblings);
    maps[texel] = -t;  // t_max so far (> 0, or infinite): the retrace starts from it
    return;
  }
  maps[texel] = map_value(t);
}

void retrace() {
  uint texels = params.resolution * params.resolution;
  uint count = retrace_count;
  uint stride = gl_NumWorkGroups.x * SGB_BAKE_MAPS_GROUP;
  for (uint k = gl_WorkGroupID.x * SGB_BAKE_MAPS_GROUP + gl_LocalInvocationIndex; k < count; k += stride) {
    uint entry = retrace_texels[k];
    uint texel = entry & ~kDroppedSiblings;
    uint row = texel / texels, ij = texel % texels;
    uint i = ij % params.resolution, j = ij / params.resolution;
    int vertex = int(params.first_vertex + row);
    SgbRayQuery q = texel_ray(vertex, i, j);
    float t = -maps[texel];
    vec2 uv;
    bool overflow = true, unused;
    if ((entry & kDroppedSiblings) != 0u) {
      // The siblings the trace dropped, found again the way it met them (from an infinite t_max).
      uvec2 dropped = sgb_bvh_dropped_records(q, sgb_bvh_grid(q), 1.0 / 0.0, uint(vertex), tile_mask(row, i, j));
      sgb_trace_loop(q, t, uv, SGB_BVH_INVALID, false, false, vertex, dropped, SGB_BVH_PATH_SIBLINGS_ONLY, false,
                     overflow, unused);
      if (overflow) t = -maps[texel];  // start over from the root with what the trace found
    }
    if (overflow) sgb_trace_loop(q, t, uv, SGB_BVH_INVALID, false, false, -1, uvec2(0u), 0u, true, unused, unused);
    maps[texel] = map_value(t);
  }
}

void main() {
  if (kRetrace)
    retrace();
  else
    trace();
}
