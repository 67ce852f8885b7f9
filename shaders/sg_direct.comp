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
#include "lib/sg_specular.glsl"
#include "shared/sg_direct.h"
#include "lib/environment.glsl"
#include "lib/sg_visibility.glsl"
#include "lib/scene_texels.glsl"
#include "lib/octahedral.glsl"
#include "lib/screen_tiles.glsl"
#include "lib/antialias.glsl"

layout(local_size_x = SGB_SG_DIRECT_GROUP_X, local_size_y = SGB_SG_DIRECT_GROUP_Y) in;
// The variant is compiled in (lavapipe runs both sides of every branch its lanes disagree on).
layout(constant_id = 0) const uint kFlags = SGB_COSINE_ACCURATE | SGB_SG_DIRECT_FLAG_SHADOWS;
const bool kAccurate = (kFlags & SGB_SG_DIRECT_FLAG_COSINE_MASK) == SGB_COSINE_ACCURATE;
const bool kShadows = (kFlags & SGB_SG_DIRECT_FLAG_SHADOWS) != 0u;
const bool kSpecular = (kFlags & SGB_SG_DIRECT_FLAG_SPECULAR) != 0u;
const bool kTraced = (kFlags & SGB_SG_DIRECT_FLAG_TRACED) != 0u;
const bool kLookup = (kFlags & SGB_SG_DIRECT_FLAG_LOOKUP) != 0u;
// Without it the three layer images are 1x1 stand-ins: no one reads them (each store costs ~4 ms at 512x512).
const bool kLayers = (kFlags & SGB_SG_DIRECT_FLAG_LAYERS) != 0u;
const bool kBackground = (kFlags & SGB_SG_DIRECT_FLAG_BACKGROUND) != 0u;

layout(binding = SGB_SG_DIRECT_BINDING_VERTICES) uniform samplerBuffer vertex_texels;
layout(binding = SGB_SG_DIRECT_BINDING_TRIANGLES) uniform usamplerBuffer triangle_texels;
layout(binding = SGB_SG_DIRECT_BINDING_MATERIALS) uniform samplerBuffer material_texels;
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
layout(binding = SGB_SG_DIRECT_BINDING_LOOKUP, rgba32ui) uniform writeonly uimage2D out_lookup;
layout(binding = SGB_SG_DIRECT_BINDING_COSINE_LUT) uniform samplerBuffer cosine_lut;
layout(push_constant, std430) uniform Params { SgDirectParams params; };


// The pixel's shading state, shared by the three lobe loops below.
vec3 px_n, px_v, px_f0;
float px_n_dot_v, px_alpha, px_ndf_amplitude;
SgWarpedNdf px_warp;
bool px_specular, px_rough_specular;
vec3 acc_diffuse, acc_spec, acc_rough;

// Adds lobe k. vis: for kind 0 the visible parts (diffuse, specular) themselves; for kind 1 the
// SSDF at the diffuse product axis and at the lobe axis; for kind 2 the diffuse visible part and
// the SSDF at the lobe axis. `kind` is a constant at every call: the unused paths compile out.
void add_lobe(uint k, vec2 vis, const uint kind) {
  vec4 ls = lobes[k].axis_sharpness;  // unit axis and sharpness within the toolkit's range (host)
  vec3 a = lobes[k].amplitude.rgb;
  vec3 p = sgb_env_rotate(ls.xyz, params.env.rotation_cos, -params.env.rotation_sin);  // world axis
  float lambda = ls.w;
  vec3 n = px_n, v = px_v;
  float cn = dot(p, n);
  // A lobe wholly below the horizon adds at most e^-20 of its energy above it (the threshold
  // 20 + log(max(lambda, 1)) is the host's, in amplitude.w); the paper's single-SG cosine leaks
  // such light, so its mode keeps every lobe.
  if (kAccurate && cn < 0.0 && lambda * (1.0 - sqrt(max(1.0 - cn * cn, 0.0))) > lobes[k].amplitude.w) return;
  // The diffuse product's axis and sharpness (sg_product with the clamped cosine's SG, unit axes):
  // where Fresnel is taken and which lobe the shadow test integrates.
  vec3 q = lambda * p + SGB_COSINE_SG_SHARPNESS * n;
  float q_len = length(q);
  vec3 dp_axis = q_len > 1e-18 ? q / q_len : n;
  float dp_sharpness = max(q_len, float(SG_MIN_SHARPNESS));
  float cosine;
  if (kAccurate) {  // the lobe's table, linear between its entries
    float u = (clamp(cn, -1.0, 1.0) + 1.0) * (0.5 * float(SGB_COSINE_LUT_INTERVALS));
    uint i = min(uint(u), SGB_COSINE_LUT_INTERVALS - 1u);
    vec2 e = texelFetch(cosine_lut, int(k * SGB_COSINE_LUT_INTERVALS + i)).xy;
    cosine = max(e.x + (u - float(i)) * e.y, 0.0);
  } else {
    cosine = kAccurate ? sg_clamped_cosine_accurate_at(SgCosineConstants(lobes[k].cosine0, lobes[k].cosine1), cn)
                       : sg_clamped_cosine_paper(p, lambda, n);
  }
  float vis_d = vis.x;
  if (kind == 1u) {  // sharp: the lobe's table of the visible part against sqrt(sharpness) * ssdf
    float z = sqrt(dp_sharpness) * clamp(vis.x, -1.5707963, 1.5707963);
    float u = (clamp(z, -SGB_VISIBLE_LUT_Z, SGB_VISIBLE_LUT_Z) / SGB_VISIBLE_LUT_Z + 1.0) * (0.5 * float(SGB_COSINE_LUT_INTERVALS));
    uint i = min(uint(u), SGB_COSINE_LUT_INTERVALS - 1u);
    vec2 e = texelFetch(cosine_lut, int((params.lobe_count + k) * SGB_COSINE_LUT_INTERVALS + i)).xy;
    vis_d = vis.x >= SGB_UNOCCLUDED ? 1.0 : (vis.x <= SGB_OCCLUDED ? 0.0 : clamp(e.x + (u - float(i)) * e.y, 0.0, 1.0));
  }
  vec3 h = sg_safe_normalize(v + dp_axis, n);
  float v_dot_h = clamp(dot(v, h), 0.0, 1.0);
  acc_diffuse += a * (vec3(1.0) - schlick(vec3(0.04), v_dot_h)) * (cosine * vis_d);  // the dielectric layer's
  // A rough lobe is smooth across the light lobe: the exact glTF specular D V F at the axis of the
  // lobe's product with the cosine, times the lobe's clamped-cosine integral.
  float n_dot_q = dot(n, dp_axis);
  if (px_rough_specular && n_dot_q > 0.0) {
    float ggx = ggx_ndf(clamp(dot(n, h), 0.0, 1.0), px_alpha);
    acc_rough += a * schlick(px_f0, v_dot_h) * (ggx * smith_visibility(n_dot_q, px_n_dot_v, px_alpha) * cosine * vis_d);
  }
  if (kSpecular && px_specular) {
    float product_sharpness;
    vec3 s = sg_specular_lobe(n, v, px_n_dot_v, px_f0, px_alpha, px_ndf_amplitude, px_warp, p, lambda, a, product_sharpness);
    acc_spec += s * (kind == 0u ? vis.y : visible_part(product_sharpness, vis.y));
  }
}

void shade() {
  ivec2 pixel = sgb_tile_pixel(uvec2(params.tile_x, params.tile_y), uvec2(SGB_SG_DIRECT_GROUP_X, SGB_SG_DIRECT_GROUP_Y));
  if (pixel.x >= int(params.width) || pixel.y >= int(params.height)) return;
  vec4 ng_tri = kBackground ? vec4(0.0, 0.0, 0.0, uintBitsToFloat(SGB_BVH_INVALID)) : imageLoad(g_geometric, pixel);
  uint tri = floatBitsToUint(ng_tri.w);
  // (The background variant runs on tiles no triangle projects to: only this block is compiled.)
  if (kBackground || tri == SGB_BVH_INVALID) {
    if (kLayers) {
      imageStore(out_diffuse, pixel, vec4(0.0));
      imageStore(out_spec_lobe, pixel, vec4(0.0));
      imageStore(out_spec_color, pixel, vec4(0.0));
    }
    imageStore(out_total, pixel, imageLoad(background, pixel));
    if (kLookup) imageStore(out_lookup, pixel, uvec4(0u));
    return;
  }
  vec3 x = imageLoad(g_position, pixel).xyz;
  vec3 n = imageLoad(g_normal, pixel).xyz;
  vec4 bary = imageLoad(g_bary, pixel);
  vec2 uv = bary.xy;
  uvec4 st = scene_triangle(triangle_texels, tri);
  SceneMaterial m = scene_material(material_texels, st.w);
  vec3 base = m.base_color_roughness.rgb;
  float roughness = clamp(m.base_color_roughness.a, 0.0, 1.0);
  float metallic = clamp(m.emission_metallic.a, 0.0, 1.0);
  vec3 emission = m.emission_metallic.rgb;

  vec3 v = sg_safe_normalize(params.camera.eye.xyz - x, n);
  px_n = n;
  px_v = v;
  px_n_dot_v = max(dot(n, v), 1e-4);
  float w0 = 1.0 - uv.x - uv.y;
  // Glossy materials (frame.h is_glossy: roughness < SGB_GLOSSY_ROUGHNESS or any metallic) get the
  // SG specular lobe when the pass has it; rough dielectrics get their specular term folded into
  // the lobe sums by evaluating the exact GGX BRDF at the diffuse product axis.
  bool glossy = roughness < SGB_GLOSSY_ROUGHNESS || metallic > 0.0;
  px_specular = kSpecular && glossy;
  px_rough_specular = !glossy;
  px_f0 = mix(vec3(0.04), base, metallic);
  vec3 diffuse_albedo = (1.0 - metallic) * base * 0.31830989;
  px_alpha = max(roughness * roughness, 1e-3);
  vec2 ndf = sg_ndf_lobe(px_alpha);
  float ndf_sharpness = ndf.x;
  px_ndf_amplitude = ndf.y;
  px_warp = sg_warp_ndf(n, v, px_n_dot_v, ndf_sharpness);
  acc_diffuse = vec3(0.0);
  acc_spec = vec3(0.0);
  acc_rough = vec3(0.0);

  // The bake's hemispheres face the vertex normals; the G-buffer's normal faces the camera: seen
  // from the back, the pixel is unshadowed.
  bool shadows = kShadows && bary.z < 0.5;
  uint K = params.lobe_count;
  uint row0 = st.x * K, row1 = st.y * K, row2 = st.z * K;
  // The host orders the lobes by sharpness, sharpest first. Lobes [0, traced_count) are traced (a
  // sun): the sun-shadow pass's rays, one bit per lobe; [traced_count, sharp_end) sharp: the
  // interpolated signed angles turned into visible parts here; [sharp_end, K) broad: their diffuse
  // visible parts per vertex (table x), interpolated.
  uint occluded = kTraced ? imageLoad(sun_mask, pixel).x : 0u;  // without traced lobes the mask is a 1x1 stand-in
  for (uint k = 0u; k < params.traced_count; ++k) {
    float vis = ((occluded >> k) & 1u) != 0u ? 0.0 : 1.0;
    add_lobe(k, vec2(vis), 0u);
  }
  for (uint k = params.traced_count; k < params.sharp_end; ++k) {
    vec2 ssdf = vec2(SGB_UNOCCLUDED);
    if (kShadows && shadows)
      ssdf = w0 * texelFetch(table, int(row0 + k)).xy + uv.x * texelFetch(table, int(row1 + k)).xy +
             uv.y * texelFetch(table, int(row2 + k)).xy;
    add_lobe(k, ssdf, 1u);
  }
  for (uint k = params.sharp_end; k < K; ++k) {
    vec2 vis = vec2(1.0, SGB_UNOCCLUDED);
    if (kShadows && shadows) {
      vis = w0 * texelFetch(table, int(row0 + k)).xy + uv.x * texelFetch(table, int(row1 + k)).xy +
            uv.y * texelFetch(table, int(row2 + k)).xy;
      vis.x = clamp(vis.x, 0.0, 1.0);
    }
    add_lobe(k, vis, 2u);
  }
  float intensity = params.env.intensity;
  vec3 diffuse = acc_diffuse * diffuse_albedo * intensity;
  vec3 spec = (acc_spec + acc_rough) * intensity;
  if (kLayers) {
    imageStore(out_diffuse, pixel, vec4(diffuse, 1.0));
    imageStore(out_spec_lobe, pixel, px_specular ? vec4(n, ndf_sharpness) : vec4(0.0));
    imageStore(out_spec_color, pixel, px_specular ? vec4(px_f0, px_ndf_amplitude) : vec4(0.0));
  }
  imageStore(out_total, pixel, vec4(emission + diffuse + spec, 1.0));
  if (kLookup) {
    vec3 d = min(diffuse, vec3(65504.0));
    imageStore(out_lookup, pixel, uvec4(floatBitsToUint(length(x - params.camera.eye.xyz)), packSnorm2x16(sgb_oct_encode(n)),
                                        packHalf2x16(d.rg), packHalf2x16(vec2(d.b, 0.0))));
  }
}

void main() {
  ivec2 pixel = sgb_tile_pixel(uvec2(params.tile_x, params.tile_y), uvec2(SGB_SG_DIRECT_GROUP_X, SGB_SG_DIRECT_GROUP_Y));
  bool skipped = SGB_AA_SLOT_SKIPPED(g_geometric, pixel);
  for (uint once = skipped ? 1u : 0u; once < 1u; ++once) shade();
}
