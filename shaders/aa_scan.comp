#version 460
// aa-scan: the exclusive prefix sums of the tiles' counts of listed pixels, tiles in row-major
// order, and their total (layout and meaning: shared/antialias.h). One work group: each lane sums
// a contiguous run of tiles, the lanes' sums are scanned in shared memory, each lane writes its
// run's offsets.
#extension GL_GOOGLE_include_directive : require

#include "shared/antialias.h"

#define SGB_AA_SCAN_LANES 64
layout(local_size_x = SGB_AA_SCAN_LANES) in;

layout(binding = SGB_AA_SCAN_BINDING_TILES, r32ui) uniform readonly uimage2D tiles;
layout(binding = SGB_AA_SCAN_BINDING_OFFSETS, r32ui) uniform writeonly uimage2D offsets;
layout(push_constant, std430) uniform Params { AaScanParams params; };

shared uint lane_sum[SGB_AA_SCAN_LANES];

ivec2 tile_of(uint t) { return ivec2(int(t % params.tiles_x), int(t / params.tiles_x)); }

void main() {
  uint lane = gl_LocalInvocationIndex;
  uint n = params.tiles_x * params.tiles_y;
  uint per_lane = (n + SGB_AA_SCAN_LANES - 1u) / SGB_AA_SCAN_LANES;
  uint begin = min(lane * per_lane, n), end = min(begin + per_lane, n);
  uint sum = 0u;
  for (uint t = begin; t < end; ++t) sum += imageLoad(tiles, tile_of(t)).x;
  lane_sum[lane] = sum;
  barrier();
  uint offset = 0u, total = 0u;
  for (uint i = 0u; i < uint(SGB_AA_SCAN_LANES); ++i) {
    offset += i < lane ? lane_sum[i] : 0u;
    total += lane_sum[i];
  }
  for (uint t = begin; t < end; ++t) {
    imageStore(offsets, tile_of(t), uvec4(offset));
    offset += imageLoad(tiles, tile_of(t)).x;
  }
  if (lane == 0u) imageStore(offsets, ivec2(0, int(params.tiles_y)), uvec4(total));
}
