#ifndef SGB_SHARED_GBUFFER_H
#define SGB_SHARED_GBUFFER_H
// Layout of the G-buffer pass: one primary ray per pixel through the BVH; per pixel what it hit.
// Pixels that hit nothing get the environment background in the radiance image (and are skipped
// by every later shading pass); pixels that hit get radiance 0 here, which shading passes add to.
#include "shared/bvh.h"

#define SGB_GBUFFER_GROUP_X 8
#define SGB_GBUFFER_GROUP_Y 8
#define SGB_GBUFFER_BINDING_NODES 0      // usamplerBuffer, BVH nodes
#define SGB_GBUFFER_BINDING_TRIANGLES 1  // samplerBuffer, BVH triangles
#define SGB_GBUFFER_BINDING_VERTICES 2   // storage buffer of SceneVertex, read
#define SGB_GBUFFER_BINDING_INDICES 3    // storage buffer of SceneTriangle, read
#define SGB_GBUFFER_BINDING_MATERIALS 4  // storage buffer of SceneMaterial, read
#define SGB_GBUFFER_BINDING_ENV 5        // storage buffer of RGB float environment texels, read
#define SGB_GBUFFER_BINDING_OUT 6        // storage buffer of GBufferTexel, written
#define SGB_GBUFFER_BINDING_RADIANCE 7   // rgba32f storage image, written

SGB_GPU_BEGIN
// The scene as the shading passes see it (one entry per scene vertex / triangle / material).
struct SceneVertex {
  vec4 position;  // xyz world; w: 1
  vec4 normal;    // xyz unit shading normal; w: 0
};

struct SceneTriangle {
  uvec4 indices;  // xyz: vertex indices; w: material index
};

struct SceneMaterial {
  vec4 base_color_roughness;  // rgb base colour, a: roughness
  vec4 emission_metallic;     // rgb emitted radiance, a: metallic
};

// One pixel. Normals face the camera (two-sided surfaces): when a ray hits a back face, the
// geometric and shading normals are flipped. A miss has triangle == SGB_BVH_INVALID and zeros.
struct GBufferTexel {
  vec4 position_depth;        // xyz world position (barycentric interpolation); w: view depth along the camera axis
  vec4 shading_normal;        // xyz interpolated vertex normal; w: uintBitsToFloat(material id)
  vec4 geometric_normal;      // xyz face normal; w: uintBitsToFloat(triangle id)
  vec4 barycentrics;          // x, y: barycentrics of v1, v2 (Embree's u, v); z, w: 0
};

struct GBufferParams {
  vec4 eye;      // xyz camera position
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
  uint triangle_count;     // 0: no geometry, every pixel is background
};
SGB_GPU_END
SGB_CHECK_SIZE(sgb::gpu::SceneVertex, 32)
SGB_CHECK_SIZE(sgb::gpu::SceneTriangle, 16)
SGB_CHECK_SIZE(sgb::gpu::SceneMaterial, 32)
SGB_CHECK_SIZE(sgb::gpu::GBufferTexel, 64)
SGB_CHECK_SIZE(sgb::gpu::GBufferParams, 96)
SGB_CHECK_OFFSET(sgb::gpu::GBufferParams, width, 64)
SGB_CHECK_OFFSET(sgb::gpu::GBufferParams, triangle_count, 92)

#endif
