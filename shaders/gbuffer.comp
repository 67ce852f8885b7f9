#version 460
// gbuffer: primary visibility. One camera ray per pixel (through the pixel centre) traced through
// the BVH; hits record position, normals, depth, triangle, barycentrics and material, misses the
// environment background (so no separate background pass runs when there is geometry).
#extension GL_GOOGLE_include_directive : require

#include "shared/gbuffer.h"
#include "lib/camera.glsl"
#include "lib/environment.glsl"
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
layout(push_constant, std430) uniform Params { GBufferParams params; };

#define SGB_BVH_GROUP_SIZE (SGB_GBUFFER_GROUP_X * SGB_GBUFFER_GROUP_Y)
#include "lib/bvh.glsl"

void main() {
  uvec2 pixel = gl_GlobalInvocationID.xy;
  if (pixel.x >= params.width || pixel.y >= params.height) return;

  // The same ray as env-background's, so a miss shows exactly the background.
  vec3 d = sgb_camera_direction(params.camera, pixel, params.width, params.height);

  uint tri = SGB_BVH_INVALID;
  vec2 uv = vec2(0.0);
  if (params.triangle_count > 0u) {
    SgbRayQuery q = sgb_make_ray_query(params.camera.eye.xyz, d, 0.0);
    float t = 1.0 / 0.0;
    tri = sgb_trace(q, t, uv, SGB_BVH_INVALID, false);
  }

  if (tri == SGB_BVH_INVALID) {
    vec3 radiance;
    SGB_ENV_RADIANCE(radiance, env_texels, params.env, d);
    imageStore(out_radiance, ivec2(pixel), vec4(radiance, 1.0));
    imageStore(g_position, ivec2(pixel), vec4(0.0));
    imageStore(g_normal, ivec2(pixel), vec4(0.0, 0.0, 0.0, uintBitsToFloat(SGB_BVH_INVALID)));
    imageStore(g_geometric, ivec2(pixel), vec4(0.0, 0.0, 0.0, uintBitsToFloat(SGB_BVH_INVALID)));
    imageStore(g_bary, ivec2(pixel), vec4(0.0));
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
    imageStore(out_radiance, ivec2(pixel), vec4(0.0, 0.0, 0.0, 1.0));
    imageStore(g_position, ivec2(pixel), vec4(p, dot(p - params.camera.eye.xyz, params.camera.forward.xyz)));
    imageStore(g_normal, ivec2(pixel), vec4(ns, uintBitsToFloat(st.w)));
    imageStore(g_geometric, ivec2(pixel), vec4(ng, uintBitsToFloat(tri)));
    imageStore(g_bary, ivec2(pixel), vec4(uv, back ? 1.0 : 0.0, 0.0));
  }
}
