#version 460
// indirect-fallback: traces the samples indirect-gather queued (its screen lookup missed them) and
// shades their hits in object space; each sample's radiance times its throughput goes to its own
// slot, pixel * N_s + k (layout and meaning: shared/indirect.h, SGB_INDIRECT_FLAG_DEFERRED).
// A grid-stride loop over the queue: every lane has a ray until the queue runs out.
#extension GL_GOOGLE_include_directive : require

#include "shared/gbuffer.h"
#include "shared/indirect.h"
#include "shared/sg_direct.h"
#include "shared/sg.h"
#include "lib/gltf_brdf.glsl"
#include "lib/sg_specular.glsl"
#include "lib/scene_texels.glsl"
#include "lib/sg_visibility.glsl"
#include "lib/environment.glsl"

layout(local_size_x = SGB_INDIRECT_FALLBACK_GROUP) in;
layout(constant_id = SGB_INDIRECT_SPEC_FLAGS) const uint kFlags = 0u;

layout(std430, binding = SGB_INDIRECT_FALLBACK_BINDING_QUEUE) readonly buffer Queue { uvec4 queue_header; uvec4 queue[]; };
layout(std430, binding = SGB_INDIRECT_FALLBACK_BINDING_SLOTS) writeonly buffer Slots { vec4 slots[]; };
layout(binding = SGB_INDIRECT_FALLBACK_BINDING_POSITION, rgba32f) uniform readonly image2D g_position;
layout(binding = SGB_INDIRECT_FALLBACK_BINDING_GEOMETRIC, rgba32f) uniform readonly image2D g_geometric;
layout(binding = SGB_INDIRECT_FALLBACK_BINDING_VERTICES) uniform samplerBuffer vertex_texels;
layout(binding = SGB_INDIRECT_FALLBACK_BINDING_TRIANGLES) uniform usamplerBuffer triangle_texels;
layout(binding = SGB_INDIRECT_FALLBACK_BINDING_MATERIALS) uniform samplerBuffer material_texels;
layout(std430, binding = SGB_INDIRECT_FALLBACK_BINDING_IRRADIANCE) readonly buffer Irradiance { vec4 irradiance[]; };
layout(binding = SGB_INDIRECT_FALLBACK_BINDING_NODES) uniform usamplerBuffer bvh_node_texels;
layout(binding = SGB_INDIRECT_FALLBACK_BINDING_BVH_TRIS) uniform samplerBuffer bvh_triangle_texels;
layout(std140, binding = SGB_INDIRECT_FALLBACK_BINDING_LOBES) uniform Lobes { SgLightLobe lobes[SGB_MAX_LIGHT_LOBES]; };
layout(binding = SGB_INDIRECT_FALLBACK_BINDING_TABLE) uniform samplerBuffer vis_table;
layout(push_constant, std430) uniform Params { IndirectParams params; };

#define SGB_BVH_GROUP_SIZE SGB_INDIRECT_FALLBACK_GROUP
#include "lib/bvh.glsl"
#include "lib/indirect_shading.glsl"

void main() {
  uint count = queue_header.x;
  uint stride = gl_NumWorkGroups.x * SGB_INDIRECT_FALLBACK_GROUP;
  for (uint i = gl_GlobalInvocationID.x; i < count; i += stride) {
    uvec4 r = queue[i];
    uint pixel_id = r.x >> 5u, k = r.x & 31u;
    ivec2 pixel = ivec2(pixel_id % params.width, pixel_id / params.width);
    vec3 x = imageLoad(g_position, pixel).xyz;
    vec4 ng_tri = imageLoad(g_geometric, pixel);
    vec3 l = sgb_oct_decode(unpackSnorm2x16(r.y));
    vec3 throughput = vec3(unpackHalf2x16(r.z), unpackHalf2x16(r.w).x);
    vec3 origin = sgb_offset_ray_origin(x, dot(ng_tri.xyz, l) >= 0.0 ? ng_tri.xyz : -ng_tri.xyz);
    float t_max = 1.0 / 0.0;
    vec2 hit_uv = vec2(0.0);
    uint hit_tri = sgb_trace(sgb_make_ray_query(origin, l, 0.0), t_max, hit_uv, floatBitsToUint(ng_tri.w), false);
    // The maps said hit and the ray escapes: nothing (that light is direct).
    vec3 c = hit_tri == SGB_BVH_INVALID ? vec3(0.0) : object_space_radiance(hit_tri, hit_uv, -l) * throughput;
    slots[pixel_id * params.samples + k] = vec4(c, 0.0);
  }
}
