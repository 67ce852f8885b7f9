#version 460
// aa-classify: how many sub-samples each 8x8 tile's pixels get (layout and meaning:
// shared/antialias.h). A pixel needs antialiasing when it differs from one of its four neighbours
// in what it sees (hit or miss, material), in its surface (shading normal, tangent plane) or in its
// direct light (contrast: shadow edges, the background's detail).
#extension GL_GOOGLE_include_directive : require

#include "shared/antialias.h"
#include "shared/bvh.h"

layout(local_size_x = SGB_AA_GROUP_X, local_size_y = SGB_AA_GROUP_Y) in;

layout(binding = SGB_AA_CLASSIFY_BINDING_POSITION, rgba32f) uniform readonly image2D g_position;
layout(binding = SGB_AA_CLASSIFY_BINDING_NORMAL, rgba32f) uniform readonly image2D g_normal;
layout(binding = SGB_AA_CLASSIFY_BINDING_GEOMETRIC, rgba32f) uniform readonly image2D g_geometric;
layout(binding = SGB_AA_CLASSIFY_BINDING_DIRECT, rgba32f) uniform readonly image2D direct;
layout(binding = SGB_AA_CLASSIFY_BINDING_TILES, r32ui) uniform writeonly uimage2D out_tiles;
layout(binding = SGB_AA_CLASSIFY_BINDING_PIXELS, r32ui) uniform writeonly uimage2D out_pixels;
layout(push_constant, std430) uniform Params { AaClassifyParams params; };


float luminance(vec3 c) { return dot(c, vec3(0.2126, 0.7152, 0.0722)); }

bool differs(ivec2 a, ivec2 b) {
  vec4 pa = imageLoad(g_position, a), pb = imageLoad(g_position, b);
  vec4 na = imageLoad(g_normal, a), nb = imageLoad(g_normal, b);
  vec4 ga = imageLoad(g_geometric, a), gb = imageLoad(g_geometric, b);
  bool hit_a = floatBitsToUint(ga.w) != SGB_BVH_INVALID, hit_b = floatBitsToUint(gb.w) != SGB_BVH_INVALID;
  float la = luminance(imageLoad(direct, a).rgb), lb = luminance(imageLoad(direct, b).rgb);
  bool contrast = abs(la - lb) > params.contrast * 0.5 * (la + lb) + 1e-3;
  if (hit_a != hit_b || contrast) return true;
  if (!hit_a) return false;
  bool material = floatBitsToUint(na.w) != floatBitsToUint(nb.w);
  bool crease = dot(na.xyz, nb.xyz) < params.normal_cos;
  // b off a's tangent plane (a silhouette over the same surface, a step) by more than a share of
  // the depth: a pixel's footprint grows with depth.
  bool step = abs(dot(pb.xyz - pa.xyz, ga.xyz)) > params.plane_distance * max(pa.w, 1e-6);
  return material || crease || step;
}

shared uint tile_needs[SGB_AA_GROUP_X * SGB_AA_GROUP_Y];
shared uint tile_total;

void main() {
  ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
  bool inside = pixel.x < int(params.width) && pixel.y < int(params.height);
  bool needs = inside && params.uniform_samples != 0u;
  if (inside && !needs) {
    if (pixel.x + 1 < int(params.width)) needs = needs || differs(pixel, pixel + ivec2(1, 0));
    if (pixel.y + 1 < int(params.height)) needs = needs || differs(pixel, pixel + ivec2(0, 1));
    if (pixel.x > 0) needs = needs || differs(pixel, pixel - ivec2(1, 0));
    if (pixel.y > 0) needs = needs || differs(pixel, pixel - ivec2(0, 1));
  }
  needs = needs && params.samples > 1u;
  uint self = gl_LocalInvocationIndex;
  tile_needs[self] = needs ? 1u : 0u;
  barrier();
  // The ranks among the tile's listed pixels, in invocation order (deterministic): one exclusive
  // scan by the first invocation (64 steps, where a scan by every invocation costs 64 each).
  if (self == 0u) {
    uint sum = 0u;
    for (uint i = 0u; i < uint(SGB_AA_GROUP_X * SGB_AA_GROUP_Y); ++i) {
      uint v = tile_needs[i];
      tile_needs[i] = sum;
      sum += v;
    }
    tile_total = sum;
  }
  barrier();
  uint rank = tile_needs[self];
  if (inside) imageStore(out_pixels, pixel, uvec4((needs ? params.samples : 1u) | (rank << 8)));
  if (self == 0u) imageStore(out_tiles, ivec2(gl_WorkGroupID.xy), uvec4(tile_total));
}
