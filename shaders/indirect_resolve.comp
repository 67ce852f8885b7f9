#version 460
// indirect-resolve: a pixel's indirect light is the gather's screen part plus its queued samples'
// slots from indirect-fallback, added in k order, so that the sum does not depend on the order in
// which the queue was filled (layout and meaning: shared/indirect.h, SGB_INDIRECT_FLAG_DEFERRED).
#extension GL_GOOGLE_include_directive : require

#include "shared/indirect.h"

layout(local_size_x = SGB_INDIRECT_GROUP_X, local_size_y = SGB_INDIRECT_GROUP_Y) in;

layout(binding = SGB_INDIRECT_RESOLVE_BINDING_PARTIAL, rgba32f) uniform readonly image2D partial;
layout(binding = SGB_INDIRECT_RESOLVE_BINDING_MASK, r32ui) uniform readonly uimage2D mask;
layout(std430, binding = SGB_INDIRECT_RESOLVE_BINDING_SLOTS) readonly buffer Slots { vec4 slots[]; };
layout(binding = SGB_INDIRECT_RESOLVE_BINDING_DIRECT, rgba32f) uniform readonly image2D direct_total;
layout(binding = SGB_INDIRECT_RESOLVE_BINDING_INDIRECT, rgba32f) uniform writeonly image2D out_indirect;
layout(binding = SGB_INDIRECT_RESOLVE_BINDING_COMBINED, rgba32f) uniform writeonly image2D out_combined;
layout(push_constant, std430) uniform Params { IndirectParams params; };

void main() {
  ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
  if (pixel.x >= int(params.width) || pixel.y >= int(params.height)) return;
  vec4 part = imageLoad(partial, pixel);
  uint m = imageLoad(mask, pixel).x;
  uint base = (uint(pixel.y) * params.width + uint(pixel.x)) * params.samples;
  vec3 sum = part.rgb;
  while (m != 0u) {
    int k = findLSB(m);
    sum += slots[base + uint(k)].rgb;
    m &= m - 1u;
  }
  vec4 direct = imageLoad(direct_total, pixel);
  imageStore(out_indirect, pixel, vec4(sum, part.a));
  imageStore(out_combined, pixel, vec4(direct.rgb + sum, direct.a));
}
