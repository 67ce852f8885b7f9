#ifndef SGB_SHARED_ENV_BACKGROUND_H
#define SGB_SHARED_ENV_BACKGROUND_H
// Layout of the env-background pass: what a perspective camera sees of the environment map.
#include "shared/camera.h"
#include "shared/environment.h"

#define SGB_ENV_BACKGROUND_GROUP_X 8
#define SGB_ENV_BACKGROUND_GROUP_Y 8
#define SGB_ENV_BACKGROUND_BINDING_OUTPUT 0  // rgba32f storage image, written
#define SGB_ENV_BACKGROUND_BINDING_TEXELS 1  // storage buffer of RGB float texels, read

SGB_GPU_BEGIN
// Push constants (std430).
struct EnvBackgroundParams {
  CameraRays camera;
  EnvironmentLookup env;
  uint width;
  uint height;
  uint pad0;
  uint pad1;
};
SGB_GPU_END
SGB_CHECK_SIZE(sgb::gpu::EnvBackgroundParams, 112)
SGB_CHECK_OFFSET(sgb::gpu::EnvBackgroundParams, env, 64)
SGB_CHECK_OFFSET(sgb::gpu::EnvBackgroundParams, width, 96)

#endif
