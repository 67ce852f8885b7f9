#version 460
// aa-accumulate: a pixel's sum over the stack's sub-samples its tile got (layout and meaning:
// shared/antialias.h); the last batch divides by the count (the box filter's mean) and stores it.
#extension GL_GOOGLE_include_directive : require

#include "shared/antialias.h"

layout(local_size_x = SGB_AA_GROUP_X, local_size_y = SGB_AA_GROUP_Y) in;

layout(binding = SGB_AA_ACCUMULATE_BINDING_SUM, rgba32f) uniform readonly image2D sum_in;
layout(binding = SGB_AA_ACCUMULATE_BINDING_LAYERS, rgba32f) uniform readonly image2D layers;
layout(binding = SGB_AA_ACCUMULATE_BINDING_TILES, r32ui) uniform readonly uimage2D tiles;
layout(binding = SGB_AA_ACCUMULATE_BINDING_OUT, rgba32f) uniform writeonly image2D out_sum;
layout(binding = SGB_AA_ACCUMULATE_BINDING_COUNT, r32f) uniform writeonly image2D out_count;
layout(binding = SGB_AA_ACCUMULATE_BINDING_ADDEND, rgba32f) uniform readonly image2D addend;
layout(push_constant, std430) uniform Params { AaAccumulateParams params; };

void main() {
  ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
  if (pixel.x >= int(params.width) || pixel.y >= int(params.height)) return;
  uint count = imageLoad(tiles, pixel / ivec2(SGB_AA_GROUP_X, SGB_AA_GROUP_Y)).x;
  int pitch = (int(params.height) + SGB_AA_GROUP_Y - 1) / SGB_AA_GROUP_Y * SGB_AA_GROUP_Y;
  vec4 sum = imageLoad(sum_in, pixel);
  // Sub-sample first_layer + l + 1 is layer l; the tile has sub-samples 0 .. count - 1.
  uint n = min(params.layers, count > params.first_layer + 1u ? count - params.first_layer - 1u : 0u);
  for (uint l = 0u; l < n; ++l) sum += imageLoad(layers, pixel + ivec2(0, int(l) * pitch));
  if (params.last != 0u) {
    vec4 mean = sum / float(count);
    if (params.add != 0u) mean.rgb = params.mean_weight * mean.rgb + imageLoad(addend, pixel).rgb;
    imageStore(out_sum, pixel, mean);
    imageStore(out_count, pixel, vec4(float(count)));
  } else {
    imageStore(out_sum, pixel, sum);
  }
}
