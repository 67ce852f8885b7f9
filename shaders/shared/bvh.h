#ifndef SGB_SHARED_BVH_H
#define SGB_SHARED_BVH_H
// The flat BVH the compute shaders traverse (built on the host by Embree's rtcBuildBVH, see
// engine/scene/bvh.h), read through RGBA32 uniform texel buffers: on lavapipe a texel fetch
// loads 16 bytes for 8 invocations at once, faster than a storage buffer's loads inside the
// traversal loop (measured with bench_rays: 3.3 -> 4.0 Mrays/s for camera rays, procedural scene).
//
// Node buffer (usamplerBuffer, RGBA32UI): texels 0 and 1 are the BvhHeader; node i occupies
// texels 2 + 2i and 3 + 2i. Node 0 is the root. A node's inner children are a pair of nodes side
// by side (c, c + 1 with c odd: one 64-byte line; a lone inner child leaves c + 1 as padding, a
// node with two empty children that no parent names). A node is binary and stores both children's boxes
// (Embree's builder may report a node's bounds before its children exist, PLATFORM.md), each
// quantized to 16 bits per coordinate on the scene's grid (origin + q * scale), rounded outwards
// by one extra step so that decoding in float never shrinks a box. A child is
//   inner node: count == 0, index = node index
//   leaf:       count in [1, 7], index = first triangle of the triangle buffer
//   empty:      ref == SGB_BVH_INVALID (never followed; a scene with a leaf root has one)
// Triangle buffer (samplerBuffer, RGBA32F): 3 texels per triangle in leaf order (v0.xyz + scene
// triangle id bits, v1.xyz, v2.xyz); spatial splits may reference a triangle from several leaves.
// Origin-path buffer (usamplerBuffer, RGBA32UI; bvh_origin_path_texels): for rays that share an
// origin (a bake vertex's), texel i is origin i's head (first record texel, record count, the
// deepest node whose box holds the origin or the child ref where the way down stops, 0); its
// records are BvhChild texels, the siblings of the nodes on that way, root first.
#include "shared/common.h"

#define SGB_BVH_INVALID 0xFFFFFFFFu
#define SGB_BVH_MAX_DEPTH 64        // traversal stack size; the builder refuses deeper trees
#define SGB_BVH_COUNT_SHIFT 29u     // child ref: index in bits 0-28, leaf triangle count in 29-31
#define SGB_BVH_INDEX_MASK 0x1FFFFFFFu
#define SGB_BVH_MAX_LEAF 7u
#define SGB_BVH_HEADER_TEXELS 2
#define SGB_BVH_REGISTER_ENTRIES 9  // the traversal's register stack (lib/bvh.glsl); deeper stacks retrace

SGB_GPU_BEGIN
struct BvhHeader {
  vec4 origin;  // xyz: the quantization grid's origin (scene bounds min); w: 0
  vec4 scale;   // xyz: grid step per axis; w: 0
};

struct BvhChild {
  uint lo_xy;   // lo.x | lo.y << 16 (grid units)
  uint lo_z_hi_x;  // lo.z | hi.x << 16
  uint hi_yz;   // hi.y | hi.z << 16
  uint ref;     // index | count << SGB_BVH_COUNT_SHIFT, or SGB_BVH_INVALID
};

struct BvhNode {
  BvhChild left;
  BvhChild right;
};

struct BvhTriangle {
  vec4 v0;  // xyz; w: uintBitsToFloat(scene triangle id)
  vec4 v1;  // xyz; w: 0
  vec4 v2;  // xyz; w: 0
};

// One ray for the ray-cast kernels (tests and benchmarks) and the hit they report.
struct Ray {
  vec4 origin_tmin;     // xyz origin, w t_min
  vec4 direction_tmax;  // xyz direction (any length: t is in its units), w t_max
};

struct RayHit {
  float t;          // hit distance in direction units; t_max of the ray when missed
  float u, v;       // barycentrics of v1 and v2 (Embree's convention): p = (1-u-v) v0 + u v1 + v v2
  uint triangle;    // scene triangle id, SGB_BVH_INVALID when missed
};
SGB_GPU_END
SGB_CHECK_SIZE(sgb::gpu::BvhHeader, 32)
SGB_CHECK_SIZE(sgb::gpu::BvhChild, 16)
SGB_CHECK_SIZE(sgb::gpu::BvhNode, 32)
SGB_CHECK_SIZE(sgb::gpu::BvhTriangle, 48)
SGB_CHECK_SIZE(sgb::gpu::Ray, 32)
SGB_CHECK_SIZE(sgb::gpu::RayHit, 16)
SGB_CHECK_OFFSET(sgb::gpu::RayHit, triangle, 12)

#endif
