#version 460
// env-background: radiance of the environment map seen through a perspective camera.
// Pixels that a later G-buffer finds no geometry in keep exactly this value.
#extension GL_GOOGLE_include_directive : require

#include "shared/env_background.h"
#include "lib/camera.glsl"
#include "lib/environment.glsl"

layout(local_size_x = SGB_ENV_BACKGROUND_GROUP_X, local_size_y = SGB_ENV_BACKGROUND_GROUP_Y) in;

layout(binding = SGB_ENV_BACKGROUND_BINDING_OUTPUT, rgba32f) uniform writeonly image2D out_radiance;
layout(std430, binding = SGB_ENV_BACKGROUND_BINDING_TEXELS) readonly buffer EnvTexels { float env_texels[]; };
layout(push_constant, std430) uniform Params { EnvBackgroundParams params; };

void main() {
  uvec2 pixel = gl_GlobalInvocationID.xy;
  if (pixel.x >= params.width || pixel.y >= params.height) return;

  vec3 d = sgb_camera_direction(params.camera, pixel, params.width, params.height);
  vec3 radiance;
  SGB_ENV_RADIANCE(radiance, env_texels, params.env, d);
  imageStore(out_radiance, ivec2(pixel), vec4(radiance, 1.0));
}
