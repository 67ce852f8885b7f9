#ifndef SGB_SHARED_ENVIRONMENT_H
#define SGB_SHARED_ENVIRONMENT_H
// How a pass looks up the environment map (texels: RGB floats in a storage buffer, row 0 =
// zenith; lookup convention in lib/environment.glsl). Host: environment_lookup() in
// engine/passes/env_background_pass.h.
#include "shared/common.h"

SGB_GPU_BEGIN
struct EnvironmentLookup {
  uint width;            // texels
  uint height;
  float rotation_cos;    // environment rotated about +Y by angle a: lookups use R_y(-a) d
  float rotation_sin;
  float intensity;       // radiance scale
  uint pad0;
  uint pad1;
  uint pad2;
};
SGB_GPU_END
SGB_CHECK_SIZE(sgb::gpu::EnvironmentLookup, 32)

#endif
