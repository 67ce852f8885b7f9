#version 460
// aa-scatter: the compacted list of the pixels that get S sub-samples (layout and meaning:
// shared/antialias.h). Invocation (x, y) of a W x pitch grid writes its pixel's entry when the
// pixel is listed, and marks slot e = y W + x empty when e is past the list's end: every slot is
// written once.
#extension GL_GOOGLE_include_directive : require

#include "shared/antialias.h"

layout(local_size_x = SGB_AA_GROUP_X, local_size_y = SGB_AA_GROUP_Y) in;

layout(binding = SGB_AA_SCATTER_BINDING_PIXELS, r32ui) uniform readonly uimage2D pixels;
layout(binding = SGB_AA_SCATTER_BINDING_OFFSETS, r32ui) uniform readonly uimage2D offsets;
layout(binding = SGB_AA_SCATTER_BINDING_LIST, r32ui) uniform writeonly uimage2D list;
layout(push_constant, std430) uniform Params { AaScatterParams params; };

void main() {
  ivec2 q = ivec2(gl_GlobalInvocationID.xy);
  if (q.x >= int(params.width) || q.y >= int(params.pitch)) return;
  uint tiles_y = (params.height + SGB_AA_GROUP_Y - 1u) / SGB_AA_GROUP_Y;
  uint total = imageLoad(offsets, ivec2(0, int(tiles_y))).x;
  uint slot = uint(q.y) * params.width + uint(q.x);
  if (slot >= total) imageStore(list, q, uvec4(SGB_AA_NO_PIXEL));
  if (q.y < int(params.height)) {
    uint v = imageLoad(pixels, q).x;
    if ((v & 0xFFu) > 1u) {
      uint e = imageLoad(offsets, q / ivec2(SGB_AA_GROUP_X, SGB_AA_GROUP_Y)).x + (v >> 8);
      imageStore(list, ivec2(int(e % params.width), int(e / params.width)), uvec4(uint(q.x) | (uint(q.y) << 16)));
    }
  }
}
