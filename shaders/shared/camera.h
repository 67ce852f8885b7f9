#ifndef SGB_SHARED_CAMERA_H
#define SGB_SHARED_CAMERA_H
// A pinhole camera as the shaders see it. Pixel (x, y) (y down, centres at +0.5) looks along
//   normalize(forward + ndc_x * right - ndc_y * up),  ndc = (pixel + 0.5 + o) / size * 2 - 1,
// o = (right.w, up.w): the sub-pixel offset of every ray from its pixel's centre (antialiasing;
// 0 at pixel centres),
// where right and up are pre-scaled by the half-extent of the image plane at distance 1
// (host: camera_ray_basis() in engine/scene/camera.h; GLSL: sgb_camera_direction in lib/camera.glsl).
#include "shared/common.h"

SGB_GPU_BEGIN
struct CameraRays {
  vec4 eye;      // xyz camera position; w: 1
  vec4 right;    // xyz: camera right * tan(yfov / 2) * aspect; w: the sub-pixel offset in x (pixels)
  vec4 up;       // xyz: camera up * tan(yfov / 2); w: the sub-pixel offset in y (pixels, down)
  vec4 forward;  // xyz: unit view direction
};
SGB_GPU_END
SGB_CHECK_SIZE(sgb::gpu::CameraRays, 64)

#endif
