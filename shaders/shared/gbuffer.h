#ifndef SGB_SHARED_GBUFFER_H
#define SGB_SHARED_GBUFFER_H
// Layout of the G-buffer pass: one primary ray per pixel through the BVH; per pixel what it hit.
// Pixels that hit nothing get the environment background in the radiance image (and are skipped
// by every later shading pass); pixels that hit get radiance 0 here, which shading passes add to.
#include "shared/bvh.h"
#include "shared/camera.h"
#include "shared/environment.h"

#define SGB_GBUFFER_GROUP_X 8
#define SGB_GBUFFER_GROUP_Y 8
#define SGB_GBUFFER_BINDING_NODES 0      // usamplerBuffer, BVH nodes
#define SGB_GBUFFER_BINDING_TRIANGLES 1  // samplerBuffer, BVH triangles
#define SGB_GBUFFER_BINDING_VERTICES 2   // RGBA32F uniform texel buffer of SceneVertex (2 texels each), read
#define SGB_GBUFFER_BINDING_INDICES 3    // RGBA32UI uniform texel buffer of SceneTriangle, read
#define SGB_GBUFFER_BINDING_AA_LIST 4   // gbuffer-aa only: aa-scatter's r32ui list of the listed pixels, read
#define SGB_GBUFFER_BINDING_ENV 5        // storage buffer of RGB float environment texels, read
#define SGB_GBUFFER_BINDING_RADIANCE 6   // rgba32f storage image, written
// The G-buffer itself: one rgba32f storage image per attribute, written; each later pass binds
// only what it reads. Images rather than buffers so that no binding meets maxStorageBufferRange
// (128 MiB on lavapipe: one 16-byte-per-pixel buffer stops at 8.4 million pixels). On lavapipe both
// cost the same (the pass: 196 ms with images, 190-199 with buffers at 1024x768); the four stores
// take about 30% of the pass (memory traffic: 137 ms without them).
#define SGB_GBUFFER_BINDING_POSITION 7   // xyz world position (barycentric interpolation); w: view depth along the camera axis
#define SGB_GBUFFER_BINDING_NORMAL 8     // xyz shading normal (interpolated vertex normals); w: uintBitsToFloat(material id)
#define SGB_GBUFFER_BINDING_GEOMETRIC 9  // xyz geometric (face) normal; w: uintBitsToFloat(triangle id)
#define SGB_GBUFFER_BINDING_BARY 10      // xy: barycentrics of v1, v2 (Embree's u, v); z: 1 where the camera sees the
                                         // triangle's back (the normals were turned to face it), else 0; w: 0
#define SGB_GBUFFER_ATTRIBUTE_BYTES 16   // per pixel and attribute
#define SGB_GBUFFER_FLAG_NO_BACKGROUND 1u  // misses: radiance 0, alpha 0 (render --no-background)
// gbuffer-aa: bits 8-15 the rotation of layer 0 in the pattern's block, bits 16-23 the block's size S.
#define SGB_GBUFFER_FLAG_AA_ROTATION_SHIFT 8u
#define SGB_GBUFFER_FLAG_AA_SAMPLES_SHIFT 16u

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

// Normals face the camera (two-sided surfaces): when a ray hits a back face, the geometric and
// shading normals are flipped. A miss has triangle == material == SGB_BVH_INVALID and zeros.

struct GBufferParams {
  CameraRays camera;
  EnvironmentLookup env;
  uint width;
  uint height;
  uint triangle_count;  // 0: no geometry, every pixel is background
  uint flags;           // SGB_GBUFFER_FLAG_*
  // gbuffer-aa (shared/antialias.h): width x height is the stack; the screen is width x
  // screen_height; layer k's offset is centred pixel sample aa_first + (rotation + k) mod S
  // (rotation and S in flags).
  uint screen_height;
  uint aa_first;
  uint pad0;
  uint pad1;
};
SGB_GPU_END
SGB_CHECK_SIZE(sgb::gpu::SceneVertex, 32)
SGB_CHECK_SIZE(sgb::gpu::SceneTriangle, 16)
SGB_CHECK_SIZE(sgb::gpu::SceneMaterial, 32)
SGB_CHECK_SIZE(sgb::gpu::GBufferParams, 128)
SGB_CHECK_OFFSET(sgb::gpu::GBufferParams, env, 64)
SGB_CHECK_OFFSET(sgb::gpu::GBufferParams, width, 96)
SGB_CHECK_OFFSET(sgb::gpu::GBufferParams, triangle_count, 104)

#endif
