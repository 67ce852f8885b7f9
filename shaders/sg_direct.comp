#version 460
// sg-direct: SG direct lighting of the G-buffer (layout and meaning: shared/sg_direct.h).
// Per pixel that hit geometry and per environment lobe k (radiance a_k exp(l_k (v.p_k - 1))):
//   diffuse  (1 - metallic) (1 - F_0.04(v.h)) base / pi * a_k * C(p_k, l_k, n) * V_d
//   specular a_k * F(v.h) * Vis(n, l, v) * (n.l) * mu_D * <warped D, G_k> * V_s      (SPECULAR flag)
// C is the clamped-cosine integral (paper: one SG; accurate: sg_clamped_cosine_accurate); the
// GGX NDF is the SG (n, 2 / alpha^2, 1 / (pi alpha^2)) warped to the incident domain (axis
// reflect(-v, n), sharpness / (4 |n.v|)); F (Schlick with F0 = mix(0.04, base, metallic)), the
// height-correlated Smith Vis and n.l are taken at the axis of the product lobe, h = normalize(v +
// that axis). V_d and V_s: the visible part of the product lobe, sg_hemispherical_integral with
// cos = sin(SSDF) over its full integral, the SSDF interpolated across the triangle with the
// barycentrics (V_d from the SSDF at the diffuse product axis, V_s from the SSDF at the lobe axis).
// Pixels seen from the back of their surface have no baked hemisphere: they are shaded unshadowed.
#extension GL_GOOGLE_include_directive : require

#include "shared/gbuffer.h"
#include "shared/sg.h"
#include "lib/gltf_brdf.glsl"
#include "shared/sg_direct.h"
#include "lib/environment.glsl"
#include "lib/sg_visibility.glsl"

layout(local_size_x = SGB_SG_DIRECT_GROUP_X, local_size_y = SGB_SG_DIRECT_GROUP_Y) in;

layout(std430, binding = SGB_SG_DIRECT_BINDING_VERTICES) readonly buffer Vertices { SceneVertex vertices[]; };
layout(std430, binding = SGB_SG_DIRECT_BINDING_TRIANGLES) readonly buffer Indices { SceneTriangle scene_triangles[]; };
layout(std430, binding = SGB_SG_DIRECT_BINDING_MATERIALS) readonly buffer Materials { SceneMaterial materials[]; };
layout(std140, binding = SGB_SG_DIRECT_BINDING_LOBES) uniform Lobes { SgLightLobe lobes[SGB_MAX_LIGHT_LOBES]; };
layout(binding = SGB_SG_DIRECT_BINDING_TABLE) uniform samplerBuffer table;
layout(binding = SGB_SG_DIRECT_BINDING_POSITION, rgba32f) uniform readonly image2D g_position;
layout(binding = SGB_SG_DIRECT_BINDING_NORMAL, rgba32f) uniform readonly image2D g_normal;
layout(binding = SGB_SG_DIRECT_BINDING_GEOMETRIC, rgba32f) uniform readonly image2D g_geometric;
layout(binding = SGB_SG_DIRECT_BINDING_BARY, rgba32f) uniform readonly image2D g_bary;
layout(binding = SGB_SG_DIRECT_BINDING_BACKGROUND, rgba32f) uniform readonly image2D background;
layout(binding = SGB_SG_DIRECT_BINDING_DIFFUSE, rgba32f) uniform writeonly image2D out_diffuse;
layout(binding = SGB_SG_DIRECT_BINDING_SPEC_LOBE, rgba32f) uniform writeonly image2D out_spec_lobe;
layout(binding = SGB_SG_DIRECT_BINDING_SPEC_COLOR, rgba32f) uniform writeonly image2D out_spec_color;
layout(binding = SGB_SG_DIRECT_BINDING_TOTAL, rgba32f) uniform writeonly image2D out_total;
layout(binding = SGB_SG_DIRECT_BINDING_SUN_MASK, r32ui) uniform readonly uimage2D sun_mask;
layout(push_constant, std430) uniform Params { SgDirectParams params; };


void main() {
  ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
  if (pixel.x >= int(params.width) || pixel.y >= int(params.height)) return;
  vec4 ng_tri = imageLoad(g_geometric, pixel);
  uint tri = floatBitsToUint(ng_tri.w);
  if (tri == SGB_BVH_INVALID) {
    imageStore(out_diffuse, pixel, vec4(0.0));
    imageStore(out_spec_lobe, pixel, vec4(0.0));
    imageStore(out_spec_color, pixel, vec4(0.0));
    imageStore(out_total, pixel, imageLoad(background, pixel));
    return;
  }
  vec3 x = imageLoad(g_position, pixel).xyz;
  vec3 ng = ng_tri.xyz;
  vec4 n_mat = imageLoad(g_normal, pixel);
  vec3 n = n_mat.xyz;
  vec2 uv = imageLoad(g_bary, pixel).xy;
  SceneTriangle st = scene_triangles[tri];
  SceneMaterial m = materials[st.indices.w];
  vec3 base = m.base_color_roughness.rgb;
  float roughness = clamp(m.base_color_roughness.a, 0.0, 1.0);
  float metallic = clamp(m.emission_metallic.a, 0.0, 1.0);
  vec3 emission = m.emission_metallic.rgb;

  vec3 v = sg_safe_normalize(params.camera.eye.xyz - x, n);
  float n_dot_v = max(dot(n, v), 1e-4);
  float w0 = 1.0 - uv.x - uv.y;
  // The bake's hemispheres face the vertex normals; the G-buffer's normal faces the camera.
  vec3 n_vertices = w0 * vertices[st.indices.x].normal.xyz + uv.x * vertices[st.indices.y].normal.xyz +
                    uv.y * vertices[st.indices.z].normal.xyz;
  bool shadows = (params.flags & SGB_SG_DIRECT_FLAG_SHADOWS) != 0u && dot(n_vertices, n) > 0.0;
  bool accurate = (params.flags & SGB_SG_DIRECT_FLAG_COSINE_MASK) == SGB_COSINE_ACCURATE;
  // Glossy materials (frame.h is_glossy: roughness < SGB_GLOSSY_ROUGHNESS or any metallic) get the
  // SG specular lobe when the pass has it; rough dielectrics get their specular term folded into
  // the lobe sums by evaluating the exact GGX BRDF at the diffuse product axis (below).
  bool glossy = roughness < SGB_GLOSSY_ROUGHNESS || metallic > 0.0;
  bool specular = (params.flags & SGB_SG_DIRECT_FLAG_SPECULAR) != 0u && glossy;
  bool rough_specular = !glossy;

  vec3 f0 = mix(vec3(0.04), base, metallic);
  vec3 diffuse_albedo = (1.0 - metallic) * base * 0.31830989;
  float alpha = max(roughness * roughness, 1e-3);
  float ndf_sharpness = sg_clamp_sharpness(2.0 / (alpha * alpha));
  // Amplitude normalised so that the SG NDF's projected area is 1 over the hemisphere, as the GGX
  // NDF's is: 2 pi mu (1/l - (1 - e^-l)/l^2) = 1. The peak-matched 1 / (pi alpha^2) keeps only 57%
  // of the energy at alpha = 1 and 93% at alpha = 0.36; the two agree as alpha -> 0.
  float ndf_amplitude = ndf_sharpness * ndf_sharpness / (6.2831853 * (ndf_sharpness + sg_expm1(-ndf_sharpness)));
  vec3 warp_axis = sg_safe_normalize(2.0 * dot(v, n) * n - v, n);
  float warp_sharpness = sg_clamp_sharpness(ndf_sharpness / (4.0 * n_dot_v));

  float c = params.env.rotation_cos, s = params.env.rotation_sin;
  uint row0 = st.indices.x * params.lobe_count, row1 = st.indices.y * params.lobe_count,
       row2 = st.indices.z * params.lobe_count;
  // Traced lobes (a sun; among the first 32, which the fit orders by energy): the sun-shadow
  // pass's rays, one bit per lobe.
  uint occluded = params.traced_sharpness > 0.0 ? imageLoad(sun_mask, pixel).x : 0u;
  vec3 diffuse = vec3(0.0), spec = vec3(0.0), rough = vec3(0.0);
  for (uint k = 0u; k < params.lobe_count; ++k) {
    vec4 ls = lobes[k].axis_sharpness;
    vec3 a = lobes[k].amplitude.rgb;
    vec3 p = sgb_env_rotate(ls.xyz, c, -s);  // world axis: the lookup rotation (R_y(-a)) inverted
    float lambda = sg_clamp_sharpness(ls.w);
    // A lobe wholly below the horizon: its value above the horizon is at most a e^{-l (1 - cos b)},
    // b its angle below, so above it adds at most 2 pi a e^{-l (1 - cos b)}, which is below e^-20
    // of its energy 2 pi a / l when l (1 - cos b) > 20 + log l. Skipped in the accurate mode (the
    // paper's single-SG cosine leaks such light, so its mode keeps every lobe).
    float cn = dot(p, n);
    if (accurate && cn < 0.0 && lambda * (1.0 - sqrt(max(1.0 - cn * cn, 0.0))) > 20.0 + log(max(lambda, 1.0))) continue;
    vec2 ssdf = vec2(SGB_UNOCCLUDED);
    if (k < 32u && params.traced_sharpness > 0.0 && lambda >= params.traced_sharpness)
      ssdf = ((occluded >> k) & 1u) != 0u ? vec2(SGB_OCCLUDED) : vec2(SGB_UNOCCLUDED);
    else if (shadows)
      ssdf = w0 * texelFetch(table, int(row0 + k)).xy + uv.x * texelFetch(table, int(row1 + k)).xy +
             uv.y * texelFetch(table, int(row2 + k)).xy;
    // Diffuse: the product with the clamped cosine's SG fixes where Fresnel is taken and which
    // lobe the shadow test integrates.
    SgProduct dp = sg_product(p, lambda, n, SGB_COSINE_SG_SHARPNESS);
    float cosine = accurate ? sg_clamped_cosine_accurate_at(SgCosineConstants(lobes[k].cosine0, lobes[k].cosine1), cn)
                            : sg_clamped_cosine_paper(p, lambda, n);
    // Broad lobes: the vertices' visible parts, interpolated (smooth where the lobe is broad);
    // sharp ones: the interpolated signed angle turned into the visible part here.
    float vis_d = lambda < SGB_BROAD_LOBE_SHARPNESS && ssdf.x < SGB_UNOCCLUDED ? clamp(ssdf.x, 0.0, 1.0)
                                                                                : visible_part(dp.sharpness, ssdf.x);
    vec3 h = sg_safe_normalize(v + dp.axis, n);
    vec3 fresnel_d = schlick(vec3(0.04), clamp(dot(v, h), 0.0, 1.0));  // the dielectric layer's
    diffuse += a * (vec3(1.0) - fresnel_d) * (cosine * vis_d);
    if (rough_specular) {
      // A rough lobe is smooth across the light lobe: the exact glTF specular D V F at the axis q
      // of the lobe's product with the cosine, times the lobe's clamped-cosine integral.
      float n_dot_q = dot(n, dp.axis);
      if (n_dot_q > 0.0) {
        float n_dot_h = clamp(dot(n, h), 0.0, 1.0);
        float ggx = ggx_ndf(n_dot_h, alpha);
        vec3 fresnel_r = schlick(f0, clamp(dot(v, h), 0.0, 1.0));
        rough += a * fresnel_r * (ggx * smith_visibility(n_dot_q, n_dot_v, alpha) * cosine * vis_d);
      }
    }

    if (specular) {
      SgProduct sp = sg_product(warp_axis, warp_sharpness, p, lambda);
      float n_dot_l = dot(n, sp.axis);
      if (n_dot_l > 0.0) {
        float inner = sg_inner_product(warp_axis, warp_sharpness, p, lambda);
        float vis_s = visible_part(sp.sharpness, ssdf.y);
        vec3 hs = sg_safe_normalize(v + sp.axis, n);
        vec3 fresnel_s = schlick(f0, clamp(dot(v, hs), 0.0, 1.0));
        spec += a * fresnel_s * (smith_visibility(n_dot_l, n_dot_v, alpha) * n_dot_l * ndf_amplitude * inner * vis_s);
      }
    }
  }
  float intensity = params.env.intensity;
  diffuse *= diffuse_albedo * intensity;
  spec = (spec + rough) * intensity;
  imageStore(out_diffuse, pixel, vec4(diffuse, 1.0));
  imageStore(out_spec_lobe, pixel, specular ? vec4(n, ndf_sharpness) : vec4(0.0));
  imageStore(out_spec_color, pixel, specular ? vec4(f0, ndf_amplitude) : vec4(0.0));
  imageStore(out_total, pixel, vec4(emission + diffuse + spec, 1.0));
}
