#version 460
// aa-accumulate: a pixel's sum over the stack's sub-samples it got (layout and meaning:
// shared/antialias.h); the last batch divides by the count (the box filter's mean) and stores it.
#extension GL_GOOGLE_include_directive : require

#include "shared/antialias.h"

layout(local_size_x = SGB_AA_GROUP_X, local_size_y = SGB_AA_GROUP_Y) in;

layout(binding = SGB_AA_ACCUMULATE_BINDING_SUM, rgba32f) uniform readonly image2D sum_in;
layout(binding = SGB_AA_ACCUMULATE_BINDING_LAYERS, rgba32f) uniform readonly image2D layers;
layout(binding = SGB_AA_ACCUMULATE_BINDING_PIXELS, r32ui) uniform readonly uimage2D pixels;
layout(binding = SGB_AA_ACCUMULATE_BINDING_OFFSETS, r32ui) uniform readonly uimage2D offsets;
layout(binding = SGB_AA_ACCUMULATE_BINDING_OUT, rgba32f) uniform writeonly image2D out_sum;
layout(binding = SGB_AA_ACCUMULATE_BINDING_COUNT, r32f) uniform writeonly image2D out_count;
layout(binding = SGB_AA_ACCUMULATE_BINDING_ADDEND, rgba32f) uniform readonly image2D addend;
layout(push_constant, std430) uniform Params { AaAccumulateParams params; };

void main() {
  ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
  if (pixel.x >= int(params.width) || pixel.y >= int(params.height)) return;
  uint v = imageLoad(pixels, pixel).x;
  uint count = v & 0xFFu;
  int pitch = (int(params.height) + SGB_AA_GROUP_Y - 1) / SGB_AA_GROUP_Y * SGB_AA_GROUP_Y;
  vec4 sum = imageLoad(sum_in, pixel);
  // Sub-sample first_layer + l + 1 is layer l; the pixel has sub-samples 0 .. count - 1, listed
  // (count > 1) at entry e of each layer.
  uint n = min(params.layers, count > params.first_layer + 1u ? count - params.first_layer - 1u : 0u);
  uint e = n > 0u ? imageLoad(offsets, pixel / ivec2(SGB_AA_GROUP_X, SGB_AA_GROUP_Y)).x + (v >> 8) : 0u;
  ivec2 slot = ivec2(int(e % params.width), int(e / params.width));
  for (uint l = 0u; l < n; ++l) sum += imageLoad(layers, slot + ivec2(0, int(l) * pitch));
  if (params.last != 0u) {
    vec4 mean = sum / float(count);
    if (params.add != 0u) mean.rgb = params.mean_weight * mean.rgb + imageLoad(addend, pixel).rgb;
    imageStore(out_sum, pixel, mean);
    imageStore(out_count, pixel, vec4(float(count)));
  } else {
    imageStore(out_sum, pixel, sum);
  }
}
