#ifndef SGB_SHARED_BAKE_MAPS_H
#define SGB_SHARED_BAKE_MAPS_H
// Layout of the "bake-maps" kernel (shaders/bake_maps.comp): for each vertex of a batch, one ray
// per texel of its R x R equal-area hemisphere map (shared/hemisphere.h), written as encoded
// distances. The vertex buffer's positions are the ray origins (bake/cpu_bake.h, bake_origins). A
// work group traces an 8 x 8 tile of one vertex's map: 64 rays from one point into neighbouring
// directions, the most coherent rays a bake has.
#include "shared/bvh.h"
#include "shared/gbuffer.h"

#define SGB_BAKE_MAPS_TILE 8
#define SGB_BAKE_MAPS_GROUP 64
#define SGB_BAKE_MAPS_BINDING_NODES 0      // storage texel buffer (RGBA32UI, read only): BVH nodes
#define SGB_BAKE_MAPS_BINDING_TRIANGLES 1  // storage texel buffer (RGBA32F, read only): BVH triangles
#define SGB_BAKE_MAPS_BINDING_VERTICES 2   // storage texel buffer (RGBA32F, read only): SceneVertex texels
#define SGB_BAKE_MAPS_BINDING_MAPS 3       // storage buffer of float: batch rows of R * R
#define SGB_BAKE_MAPS_BINDING_PATHS 4      // storage texel buffer (RGBA32UI, read only): the origins' paths (shared/bvh.h)
#define SGB_BAKE_MAPS_BINDING_RETRACE 5    // storage buffer: count, 3 pads, then batch texel indices
#define SGB_BAKE_MAPS_RETRACE_HEADER_BYTES 16
#define SGB_BAKE_MAPS_RETRACE_GROUPS 256   // groups of the retrace's grid-stride loop (at most)

// bake-tile-masks (shaders/bake_tile_masks.comp): per (vertex row, mask tile) a uvec2, bit k set
// when the mask tile's rays may hit the vertex's path record k (origin paths hold at most 63
// records: SGB_BVH_MAX_DEPTH). A mask tile is the 4 x 2 texels that one SIMD vector of bake-maps
// traces on lavapipe (8 invocations); ceil(R / 4) x ceil(R / 2) of them per map, row-major. Work
// groups of 64 mask tiles of one row.
#define SGB_BAKE_MASK_TILE_W 4
#define SGB_BAKE_MASK_TILE_H 2
#define SGB_BAKE_MASK_TILES_X(r) (((r) + SGB_BAKE_MASK_TILE_W - 1u) / SGB_BAKE_MASK_TILE_W)  // across an R x R map
#define SGB_BAKE_MASK_TILES_Y(r) (((r) + SGB_BAKE_MASK_TILE_H - 1u) / SGB_BAKE_MASK_TILE_H)  // down it
#define SGB_BAKE_TILE_MASKS_GROUP 64
#define SGB_BAKE_TILE_MASKS_BINDING_NODES 0     // uniform texel buffer (BVH nodes: the header's grid)
#define SGB_BAKE_TILE_MASKS_BINDING_VERTICES 1  // uniform texel buffer (RGBA32F): SceneVertex texels
#define SGB_BAKE_TILE_MASKS_BINDING_PATHS 2     // uniform texel buffer (RGBA32UI): the origins' paths
#define SGB_BAKE_TILE_MASKS_BINDING_CONES 3     // uniform texel buffer (RGBA32F): BakeTileCone per mask tile
#define SGB_BAKE_TILE_MASKS_BINDING_MASKS 4     // storage buffer of uvec2, written
#define SGB_BAKE_MAPS_BINDING_MASKS 6           // bake-maps: the masks, read

SGB_GPU_BEGIN
// The cone holding every direction of a mask tile of the map, in the vertex frame: axis, and the cosine
// of its half-angle (with a margin for rounding).
struct BakeTileCone {
  vec4 axis_cos;
};

struct BakeMapsParams {
  uint first_vertex;    // scene vertex of row 0
  uint vertex_count;    // rows in this dispatch
  uint resolution;      // R
  uint tiles_per_side;  // ceil(R / 8)
  float distance_scale;
  float pad2;
  uint pad0, pad1;
};
SGB_GPU_END
SGB_CHECK_SIZE(sgb::gpu::BakeMapsParams, 32)

#endif
