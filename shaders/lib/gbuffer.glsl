#ifndef SGB_LIB_GBUFFER_GLSL
#define SGB_LIB_GBUFFER_GLSL
// The G-buffer's shader body, for "gbuffer" (gbuffer.comp: one camera ray per pixel, at the
// camera's sub-pixel offset) and "gbuffer-aa" (gbuffer_aa.comp, SGB_GBUFFER_AA defined: the
// antialiasing sub-samples stacked in layers, shared/antialias.h). Hits record position, normals,
// depth, triangle, barycentrics and material, misses the environment background (so no separate
// background pass runs when there is geometry), or black with alpha 0 without the background.

#include "shared/antialias.h"
#include "shared/gbuffer.h"
#include "lib/camera.glsl"
#include "lib/environment.glsl"
#include "lib/pixel_samples.glsl"
#include "lib/scene_texels.glsl"

layout(local_size_x = SGB_GBUFFER_GROUP_X, local_size_y = SGB_GBUFFER_GROUP_Y) in;

layout(binding = SGB_GBUFFER_BINDING_NODES) uniform usamplerBuffer bvh_node_texels;
layout(binding = SGB_GBUFFER_BINDING_TRIANGLES) uniform samplerBuffer bvh_triangle_texels;
layout(binding = SGB_GBUFFER_BINDING_VERTICES) uniform samplerBuffer vertex_texels;
layout(binding = SGB_GBUFFER_BINDING_INDICES) uniform usamplerBuffer triangle_texels;
layout(std430, binding = SGB_GBUFFER_BINDING_ENV) readonly buffer EnvTexels { float env_texels[]; };
layout(binding = SGB_GBUFFER_BINDING_POSITION, rgba32f) uniform writeonly image2D g_position;
layout(binding = SGB_GBUFFER_BINDING_NORMAL, rgba32f) uniform writeonly image2D g_normal;
layout(binding = SGB_GBUFFER_BINDING_GEOMETRIC, rgba32f) uniform writeonly image2D g_geometric;
layout(binding = SGB_GBUFFER_BINDING_BARY, rgba32f) uniform writeonly image2D g_bary;
layout(binding = SGB_GBUFFER_BINDING_RADIANCE, rgba32f) uniform writeonly image2D out_radiance;
#ifdef SGB_GBUFFER_AA
layout(binding = SGB_GBUFFER_BINDING_AA_LIST, r32ui) uniform readonly uimage2D aa_list;
#endif
layout(push_constant, std430) uniform Params { GBufferParams params; };

#define SGB_BVH_GROUP_SIZE (SGB_GBUFFER_GROUP_X * SGB_GBUFFER_GROUP_Y)
#include "lib/bvh.glsl"

// `pixel` on the screen, its ray `d`; results stored at `at` (the stack's slot for gbuffer-aa);
// `id`: g_bary.w's bits (gbuffer-aa: the slot's uncompacted position + 1, shared/antialias.h).
void shade_pixel(uvec2 pixel, vec3 d, ivec2 at, uint id) {
  uint tri = SGB_BVH_INVALID;
  vec2 uv = vec2(0.0);
  if (params.triangle_count > 0u) {
    SgbRayQuery q = sgb_make_ray_query(params.camera.eye.xyz, d, 0.0);
    float t = 1.0 / 0.0;
    tri = sgb_trace(q, t, uv, SGB_BVH_INVALID, false);
  }

  if (tri == SGB_BVH_INVALID) {
    vec3 radiance = vec3(0.0);
    float alpha = 0.0;
    if ((params.flags & SGB_GBUFFER_FLAG_NO_BACKGROUND) == 0u) {
      SGB_ENV_RADIANCE(radiance, env_texels, params.env, d);
      alpha = 1.0;
    }
    imageStore(out_radiance, at, vec4(radiance, alpha));
    imageStore(g_position, at, vec4(0.0));
    imageStore(g_normal, at, vec4(0.0, 0.0, 0.0, uintBitsToFloat(SGB_BVH_INVALID)));
    imageStore(g_geometric, at, vec4(0.0, 0.0, 0.0, uintBitsToFloat(SGB_BVH_INVALID)));
    imageStore(g_bary, at, vec4(0.0, 0.0, 0.0, uintBitsToFloat(id)));
  } else {
    uvec4 st = scene_triangle(triangle_texels, tri);
    vec3 pa = scene_vertex_position(vertex_texels, st.x), pb = scene_vertex_position(vertex_texels, st.y),
         pc = scene_vertex_position(vertex_texels, st.z);
    float w = 1.0 - uv.x - uv.y;
    // Interpolated, not eye + t d: the position lies on the triangle to float precision, which
    // is what rays leaving the surface need.
    vec3 p = w * pa + uv.x * pb + uv.y * pc;
    vec3 ng = normalize(cross(pb - pa, pc - pa));
    vec3 ns = w * scene_vertex_normal(vertex_texels, st.x) + uv.x * scene_vertex_normal(vertex_texels, st.y) +
              uv.y * scene_vertex_normal(vertex_texels, st.z);
    float ns_len = length(ns);
    ns = ns_len > 0.0 ? ns / ns_len : ng;
    bool back = dot(ng, d) > 0.0;
    if (back) {
      ng = -ng;
      ns = -ns;
    }
    imageStore(out_radiance, at, vec4(0.0, 0.0, 0.0, 1.0));
    imageStore(g_position, at, vec4(p, dot(p - params.camera.eye.xyz, params.camera.forward.xyz)));
    imageStore(g_normal, at, vec4(ns, uintBitsToFloat(st.w)));
    imageStore(g_geometric, at, vec4(ng, uintBitsToFloat(tri)));
    imageStore(g_bary, at, vec4(uv, back ? 1.0 : 0.0, uintBitsToFloat(id)));
  }
}

#ifndef SGB_GBUFFER_AA
void main() {
  uvec2 pixel = gl_GlobalInvocationID.xy;
  if (pixel.x >= params.width || pixel.y >= params.height) return;
  // The same ray as env-background's, so a miss shows exactly the background.
  shade_pixel(pixel, sgb_camera_direction(params.camera, pixel, params.width, params.height), ivec2(pixel), 0u);
}
#else
void main() {
  uvec2 at = gl_GlobalInvocationID.xy;
  if (at.x >= params.width || at.y >= params.height) return;
  // Layer k holds sub-sample k + 1 of the listed pixels (rows padded to whole tiles; the list is
  // compacted, so the slots past its end fill whole tiles and every lane of those agrees).
  uint pitch = (params.screen_height + SGB_GBUFFER_GROUP_Y - 1u) / SGB_GBUFFER_GROUP_Y * SGB_GBUFFER_GROUP_Y;
  uint layer = at.y / pitch;
  uvec2 slot = uvec2(at.x, at.y - layer * pitch);
  uint entry = imageLoad(aa_list, ivec2(slot)).x;
  if (entry == SGB_AA_NO_PIXEL) {
    // Not needed here: later passes skip the slot (lib/antialias.glsl), aa-accumulate never reads it.
    imageStore(g_geometric, ivec2(at), vec4(0.0, 0.0, 0.0, uintBitsToFloat(SGB_AA_SKIPPED)));
    return;
  }
  uvec2 pixel = uvec2(entry & 0xFFFFu, entry >> 16);
  CameraRays c = params.camera;
  uint rotation = (params.flags >> SGB_GBUFFER_FLAG_AA_ROTATION_SHIFT) & 0xFFu;
  uint samples = (params.flags >> SGB_GBUFFER_FLAG_AA_SAMPLES_SHIFT) & 0xFFu;
  vec2 o = sgb_centred_pixel_sample(params.aa_first + (rotation + layer) % samples, samples) - 0.5;
  c.right.w = o.x;
  c.up.w = o.y;
  shade_pixel(pixel, sgb_camera_direction(c, pixel, params.width, params.screen_height), ivec2(at),
              (layer * pitch + pixel.y) * params.width + pixel.x + 1u);
}
#endif

#endif
