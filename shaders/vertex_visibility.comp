#version 460
// vertex-visibility: per scene vertex and environment lobe, the baked SSDF at two directions of the
// vertex's frame (layout and meaning: shared/sg_direct.h). One invocation per vertex: its N_V
// visibility coefficients stay in registers while it walks the lobes; a texel's N_V basis values
// are contiguous, so each bilinear tap reads four short runs.
#extension GL_GOOGLE_include_directive : require

#include "shared/gbuffer.h"
#include "shared/hemisphere.h"
#include "shared/sg.h"
#include "shared/sg_direct.h"
#include "lib/environment.glsl"
#include "lib/sg_visibility.glsl"
#include "lib/scene_texels.glsl"

layout(local_size_x = SGB_VERTEX_VISIBILITY_GROUP) in;
// N_V / 4 rounded up: a texel's basis values (a vertex's coefficients) as that many vec4s.
layout(constant_id = 0) const uint kQuads = 8u;

// Texel buffers and a uniform buffer, not storage buffers: lavapipe loads a storage buffer whose
// address differs between lanes one lane at a time.
layout(binding = SGB_VERTEX_VISIBILITY_BINDING_VERTICES) uniform samplerBuffer vertex_texels;
layout(std140, binding = SGB_VERTEX_VISIBILITY_BINDING_LOBES) uniform Lobes { SgLightLobe lobes[SGB_MAX_LIGHT_LOBES]; };
layout(binding = SGB_VERTEX_VISIBILITY_BINDING_VIS_MEAN) uniform samplerBuffer vis_mean;
layout(binding = SGB_VERTEX_VISIBILITY_BINDING_VIS_BASIS) uniform samplerBuffer vis_basis;
layout(binding = SGB_VERTEX_VISIBILITY_BINDING_VIS_COEFFS) uniform samplerBuffer vis_coeffs;
layout(std430, binding = SGB_VERTEX_VISIBILITY_BINDING_TABLE) writeonly buffer Table { vec2 table[]; };
layout(std430, binding = SGB_VERTEX_VISIBILITY_BINDING_IRRADIANCE) writeonly buffer Irradiance { vec4 irradiance[]; };
layout(push_constant, std430) uniform Params { VertexVisibilityParams params; };

vec4 coeff[kQuads];

float reconstruct(uint texel) {
  float v = texelFetch(vis_mean, int(texel)).x;
  uint base = texel * kQuads;
  for (uint j = 0u; j < kQuads; ++j) v += dot(texelFetch(vis_basis, int(base + j)), coeff[j]);
  return v;
}

// The SSDF at a unit direction of the vertex frame (local z = normal), bilinear between texel
// centres; directions below the horizon are taken at the horizon (the cosine term handles them).
float ssdf_at(vec3 local) {
  vec3 l = local;
  if (l.z < 0.0) l = sg_safe_normalize(vec3(l.xy, 0.0), vec3(1.0, 0.0, 0.0));
  vec2 s = sgb_hemisphere_coordinate(l);
  float r = float(params.resolution);
  vec2 x = clamp(s * r - 0.5, vec2(0.0), vec2(r - 1.0));
  uvec2 i0 = uvec2(floor(x));
  uvec2 i1 = min(i0 + 1u, uvec2(params.resolution - 1u));
  vec2 w = x - vec2(i0);
  float v00 = reconstruct(i0.y * params.resolution + i0.x);
  float v10 = reconstruct(i0.y * params.resolution + i1.x);
  float v01 = reconstruct(i1.y * params.resolution + i0.x);
  float v11 = reconstruct(i1.y * params.resolution + i1.x);
  return mix(mix(v00, v10, w.x), mix(v01, v11, w.x), w.y);
}

void main() {
  uint v = gl_GlobalInvocationID.x;
  if (v >= params.vertex_count) return;
  for (uint j = 0u; j < kQuads; ++j) coeff[j] = texelFetch(vis_coeffs, int(v * kQuads + j));
  vec3 n = scene_vertex_normal(vertex_texels, v);
  mat3 frame = sgb_vertex_frame(n);
  mat3 to_local = transpose(frame);
  float c = params.env.rotation_cos, s = params.env.rotation_sin;
  vec3 e = vec3(0.0);
  for (uint k = 0u; k < params.lobe_count; ++k) {
    vec4 ls = lobes[k].axis_sharpness;
    vec3 p = sgb_env_rotate(ls.xyz, c, -s);  // world axis: the lookup rotation (R_y(-a)) inverted
    float lambda = sg_clamp_sharpness(ls.w);
    // The lobe's product with the vertex's cosine SG: its axis q and sharpness, once.
    vec3 product = lambda * p + SGB_COSINE_SG_SHARPNESS * n;
    float product_sharpness = length(product);
    vec3 q = sg_safe_normalize(product, n);
    float at_axis = params.lobe_axis != 0u ? ssdf_at(to_local * p) : 0.0;
    float at_product = ssdf_at(to_local * q);
    // Broad lobes: the visible part itself (sg-direct interpolates it; it varies slowly where the
    // lobe is broad), so the pixels skip its integral; sharp ones keep the signed angle.
    if (lambda < SGB_BROAD_LOBE_SHARPNESS)
      at_product = visible_part(product_sharpness, at_product);
    table[v * params.lobe_count + k] = vec2(at_product, at_axis);
    float cosine = params.cosine == SGB_COSINE_ACCURATE
                       ? sg_clamped_cosine_accurate_at(SgCosineConstants(lobes[k].cosine0, lobes[k].cosine1), dot(p, n))
                       : sg_clamped_cosine_paper(p, lambda, n);
    float vis = lambda < SGB_BROAD_LOBE_SHARPNESS ? at_product : visible_part(product_sharpness, at_product);
    e += lobes[k].amplitude.rgb * (cosine * vis);
  }
  irradiance[v] = vec4(e, 0.0);
}
