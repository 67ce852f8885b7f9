#version 460
// sun-shadow: for the traced lobes (the first params.traced_count, at most 32: a sun), one
// shadow ray per pixel toward the lobe's axis through the BVH; bit k of the R32UI mask is set when
// lobe k is occluded (layout: shared/sg_direct.h). Its own pass so that the traversal's code stays
// out of sg-direct's lobe loop: inside that shader it slowed every lobe down (311 against 160 ms
// for sg-direct at 512x512, K 32, on lavapipe), while the rays themselves cost about 20 ms.
#extension GL_GOOGLE_include_directive : require

#include "shared/gbuffer.h"
#include "shared/sg.h"
#include "shared/sg_direct.h"
#include "lib/environment.glsl"
#include "lib/screen_tiles.glsl"
#include "lib/antialias.glsl"

layout(local_size_x = SGB_SG_DIRECT_GROUP_X, local_size_y = SGB_SG_DIRECT_GROUP_Y) in;
// 1: the tiles outside the geometry's screen rectangle (passes/screen_tiles.h): an empty mask only.
layout(constant_id = 0) const uint kBackground = 0u;

layout(std140, binding = SGB_SUN_SHADOW_BINDING_LOBES) uniform Lobes { SgLightLobe lobes[SGB_MAX_LIGHT_LOBES]; };
layout(binding = SGB_SUN_SHADOW_BINDING_POSITION, rgba32f) uniform readonly image2D g_position;
layout(binding = SGB_SUN_SHADOW_BINDING_GEOMETRIC, rgba32f) uniform readonly image2D g_geometric;
layout(binding = SGB_SUN_SHADOW_BINDING_NODES) uniform usamplerBuffer bvh_node_texels;
layout(binding = SGB_SUN_SHADOW_BINDING_BVH_TRIS) uniform samplerBuffer bvh_triangle_texels;
layout(binding = SGB_SUN_SHADOW_BINDING_MASK, r32ui) uniform writeonly uimage2D out_mask;
layout(push_constant, std430) uniform Params { SgDirectParams params; };

#define SGB_BVH_GROUP_SIZE (SGB_SG_DIRECT_GROUP_X * SGB_SG_DIRECT_GROUP_Y)
#include "lib/bvh.glsl"

void shade() {
  ivec2 pixel = sgb_tile_pixel(uvec2(params.tile_x, params.tile_y), uvec2(SGB_SG_DIRECT_GROUP_X, SGB_SG_DIRECT_GROUP_Y));
  if (pixel.x >= int(params.width) || pixel.y >= int(params.height)) return;
  if (kBackground != 0u) {
    imageStore(out_mask, pixel, uvec4(0u));
    return;
  }
  vec4 ng_tri = imageLoad(g_geometric, pixel);
  uint tri = floatBitsToUint(ng_tri.w);
  uint occluded = 0u;
  if (tri != SGB_BVH_INVALID && params.traced_count > 0u) {
    vec3 x = imageLoad(g_position, pixel).xyz;
    vec3 ng = ng_tri.xyz;
    float c = params.env.rotation_cos, s = params.env.rotation_sin;
    // A lobe whose axis lies within its own width (1 / sqrt(sharpness)) of the previous traced
    // ray's takes that ray's answer: a fitted sun is a core and a halo on nearly the same axis
    // (0.1 degrees apart under the park map), and one ray serves both.
    vec3 last_axis = vec3(0.0);
    bool last_hit = false;
    // The traced lobes are the first traced_count (the host orders the lobes by sharpness).
    for (uint k = 0u; k < params.traced_count; ++k) {
      vec4 ls = lobes[k].axis_sharpness;
      vec3 p = sgb_env_rotate(ls.xyz, c, -s);  // world axis: the lookup rotation (R_y(-a)) inverted
      vec3 gap = p - last_axis;
      if (dot(gap, gap) * ls.w > 1.0) {
        float t_max = 1.0 / 0.0;
        vec2 hit_uv;
        SgbRayQuery sq = sgb_make_ray_query(sgb_offset_ray_origin(x, dot(ng, p) >= 0.0 ? ng : -ng), p, 0.0);
        last_hit = sgb_trace(sq, t_max, hit_uv, tri, true) != SGB_BVH_INVALID;
        last_axis = p;
      }
      if (last_hit) occluded |= 1u << k;
    }
  }
  imageStore(out_mask, pixel, uvec4(occluded, 0u, 0u, 0u));
}

void main() {
  ivec2 pixel = sgb_tile_pixel(uvec2(params.tile_x, params.tile_y), uvec2(SGB_SG_DIRECT_GROUP_X, SGB_SG_DIRECT_GROUP_Y));
  bool skipped = SGB_AA_SLOT_SKIPPED(g_geometric, pixel);
  for (uint once = skipped ? 1u : 0u; once < 1u; ++once) shade();
}
