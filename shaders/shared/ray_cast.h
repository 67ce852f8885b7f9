#ifndef SGB_SHARED_RAY_CAST_H
#define SGB_SHARED_RAY_CAST_H
// Layout of the ray-cast kernel: a buffer of rays in, a buffer of hits out. Used by the traversal
// tests (against Embree) and the ray benchmark; the renderer's passes trace their own rays.
#include "shared/bvh.h"

#define SGB_RAY_CAST_GROUP 64
#define SGB_RAY_CAST_BINDING_NODES 0
#define SGB_RAY_CAST_BINDING_TRIANGLES 1
#define SGB_RAY_CAST_BINDING_RAYS 2
#define SGB_RAY_CAST_BINDING_HITS 3

#define SGB_RAY_CAST_CLOSEST 0u
#define SGB_RAY_CAST_ANY 1u

SGB_GPU_BEGIN
struct RayCastParams {
  uint ray_count;
  uint mode;             // SGB_RAY_CAST_CLOSEST or SGB_RAY_CAST_ANY
  uint ignore_triangle;  // SGB_BVH_INVALID for none
  uint pad0;
};
SGB_GPU_END
SGB_CHECK_SIZE(sgb::gpu::RayCastParams, 16)

#endif
