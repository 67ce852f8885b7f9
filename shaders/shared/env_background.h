#ifndef SGB_SHARED_ENV_BACKGROUND_H
#define SGB_SHARED_ENV_BACKGROUND_H
// Layout of the env-background pass: what a perspective camera sees of the environment map.
#include "shared/common.h"

#define SGB_ENV_BACKGROUND_GROUP_X 8
#define SGB_ENV_BACKGROUND_GROUP_Y 8
#define SGB_ENV_BACKGROUND_BINDING_OUTPUT 0  // rgba32f storage image, written
#define SGB_ENV_BACKGROUND_BINDING_TEXELS 1  // storage buffer of RGB float texels, read

SGB_GPU_BEGIN
// Push constants (std430). A pixel (x, y) (y down) looks along
//   normalize(forward + ndc_x * right + ndc_y * up),  ndc in [-1, 1], ndc_y = +1 at the top row,
// where right and up are pre-scaled by the half-extent of the image plane at distance 1.
struct EnvBackgroundParams {
  vec4 right;    // xyz: camera right * tan(yfov / 2) * aspect
  vec4 up;       // xyz: camera up * tan(yfov / 2)
  vec4 forward;  // xyz: unit view direction
  uint width;
  uint height;
  uint env_width;
  uint env_height;
  float env_rotation_cos;  // environment rotated about +Y by angle a: lookups use R_y(-a) d
  float env_rotation_sin;
  float env_intensity;
  uint pad0;
};
SGB_GPU_END
SGB_CHECK_SIZE(sgb::gpu::EnvBackgroundParams, 80)
SGB_CHECK_OFFSET(sgb::gpu::EnvBackgroundParams, width, 48)
SGB_CHECK_OFFSET(sgb::gpu::EnvBackgroundParams, env_rotation_cos, 64)
SGB_CHECK_OFFSET(sgb::gpu::EnvBackgroundParams, env_intensity, 72)

#endif
