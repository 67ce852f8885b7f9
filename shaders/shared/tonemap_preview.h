#ifndef SGB_SHARED_TONEMAP_PREVIEW_H
#define SGB_SHARED_TONEMAP_PREVIEW_H
// Layout of the tonemap-preview pass: linear HDR radiance -> 8-bit sRGB for people to look at.
#include "shared/common.h"

#define SGB_TONEMAP_GROUP_X 8
#define SGB_TONEMAP_GROUP_Y 8
#define SGB_TONEMAP_BINDING_INPUT 0   // rgba32f storage image, read
#define SGB_TONEMAP_BINDING_OUTPUT 1  // rgba8 storage image, written

SGB_GPU_BEGIN
struct TonemapParams {
  uint width;
  uint height;
  float exposure_scale;  // 2^EV applied before the sRGB transfer curve
  uint pad0;
};
SGB_GPU_END
SGB_CHECK_SIZE(sgb::gpu::TonemapParams, 16)
SGB_CHECK_OFFSET(sgb::gpu::TonemapParams, exposure_scale, 8)

#endif
