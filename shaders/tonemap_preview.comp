#version 460
// tonemap-preview: exposure, then the sRGB transfer curve, into an 8-bit image for people.
#extension GL_GOOGLE_include_directive : require

#include "shared/tonemap_preview.h"

layout(local_size_x = SGB_TONEMAP_GROUP_X, local_size_y = SGB_TONEMAP_GROUP_Y) in;

layout(binding = SGB_TONEMAP_BINDING_INPUT, rgba32f) uniform readonly image2D in_radiance;
layout(binding = SGB_TONEMAP_BINDING_OUTPUT, rgba8) uniform writeonly image2D out_preview;
layout(push_constant, std430) uniform Params { TonemapParams params; };

vec3 srgb_encode(vec3 linear) {
  vec3 c = clamp(linear, 0.0, 1.0);
  return mix(c * 12.92, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, greaterThan(c, vec3(0.0031308)));
}

void main() {
  uvec2 pixel = gl_GlobalInvocationID.xy;
  if (pixel.x >= params.width || pixel.y >= params.height) return;
  vec3 radiance = imageLoad(in_radiance, ivec2(pixel)).rgb;
  // NaN must not become a plausible colour (lavapipe's clamp drops NaN, PLATFORM.md): show magenta.
  bool bad = any(isnan(radiance)) || any(isinf(radiance));
  vec3 display = bad ? vec3(1.0, 0.0, 1.0) : srgb_encode(radiance * params.exposure_scale);
  imageStore(out_preview, ivec2(pixel), vec4(display, 1.0));
}
