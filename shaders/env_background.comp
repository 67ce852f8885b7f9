#version 460
// env-background: radiance of the environment map seen through a perspective camera.
// Pixels that a later G-buffer finds no geometry in keep exactly this value.
#extension GL_GOOGLE_include_directive : require

#include "shared/env_background.h"
#include "lib/environment.glsl"

layout(local_size_x = SGB_ENV_BACKGROUND_GROUP_X, local_size_y = SGB_ENV_BACKGROUND_GROUP_Y) in;

layout(binding = SGB_ENV_BACKGROUND_BINDING_OUTPUT, rgba32f) uniform writeonly image2D out_radiance;
layout(std430, binding = SGB_ENV_BACKGROUND_BINDING_TEXELS) readonly buffer EnvTexels { float env_texels[]; };
layout(push_constant, std430) uniform Params { EnvBackgroundParams params; };

void main() {
  uvec2 pixel = gl_GlobalInvocationID.xy;
  if (pixel.x >= params.width || pixel.y >= params.height) return;

  vec2 ndc = (vec2(pixel) + 0.5) / vec2(params.width, params.height) * 2.0 - 1.0;
  vec3 d = normalize(params.forward.xyz + ndc.x * params.right.xyz - ndc.y * params.up.xyz);
  // Rotating the environment by +a about +Y is looking it up in the direction rotated by -a.
  float c = params.env_rotation_cos, s = params.env_rotation_sin;
  vec3 d_env = vec3(c * d.x - s * d.z, d.y, s * d.x + c * d.z);

  vec3 radiance;
  SGB_ENV_BILINEAR(radiance, env_texels, params.env_width, params.env_height, sgb_equirect_uv(d_env));
  imageStore(out_radiance, ivec2(pixel), vec4(radiance * params.env_intensity, 1.0));
}
