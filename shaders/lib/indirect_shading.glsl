#ifndef SGB_LIB_INDIRECT_SHADING_GLSL
#define SGB_LIB_INDIRECT_SHADING_GLSL
// Shading of the indirect gather's hits, shared by indirect-gather and indirect-fallback (layout:
// shared/indirect.h). The including shader declares triangle_texels, material_texels,
// vertex_texels (lib/scene_texels.glsl), irradiance[], lobes[], vis_table, params (IndirectParams)
// and kFlags, and includes shared/sg.h, shared/sg_direct.h, lib/gltf_brdf.glsl,
// lib/sg_specular.glsl, lib/sg_visibility.glsl and lib/environment.glsl.

#include "lib/octahedral.glsl"

// The SG specular light a glossy surface point reflects toward wo (unit, away from the surface):
// sg-direct's specular term (shared/sg_direct.h) re-evaluated for that direction, each lobe's
// visible part from the bake's SSDF at the lobe axis interpolated over the point's triangle
// (corners `verts`, weights `w`). n: its shading normal; the GGX NDF as the SG (n, ndf_sharpness,
// ndf_amplitude) warped to the incident domain for wo.
vec3 specular_toward(vec3 n, vec3 wo, vec3 f0, float ndf_sharpness, float ndf_amplitude, uvec3 verts, vec3 w) {
  float n_dot_v = max(dot(n, wo), 1e-4);
  float alpha = sqrt(2.0 / max(ndf_sharpness, 2.0));
  SgWarpedNdf warp = sg_warp_ndf(n, wo, n_dot_v, ndf_sharpness);
  uint K = params.lobe_count;
  vec3 spec = vec3(0.0);
  for (uint k = 0u; k < K; ++k) {
    vec4 ls = lobes[k].axis_sharpness;
    vec3 p = sgb_env_rotate(ls.xyz, params.rotation_cos, -params.rotation_sin);
    float product_sharpness;
    vec3 s = sg_specular_lobe(n, wo, n_dot_v, f0, alpha, ndf_amplitude, warp, p, ls.w, lobes[k].amplitude.rgb, product_sharpness);
    float ssdf = w.x * texelFetch(vis_table, int(verts.x * K + k)).y + w.y * texelFetch(vis_table, int(verts.y * K + k)).y +
                 w.z * texelFetch(vis_table, int(verts.z * K + k)).y;
    spec += s * visible_part(product_sharpness, ssdf);
  }
  return spec * params.env_intensity;
}

// Object-space shading of a traced hit: the hit's albedo times its vertices' shadowed diffuse
// irradiance, interpolated (plus its emission); a glossy hit (glossy variant) adds its SG specular
// light toward wo, the direction back to the gathering point.
vec3 object_space_radiance(uint hit_tri, vec2 hit_uv, vec3 wo) {
  uvec4 ht = scene_triangle(triangle_texels, hit_tri);
  SceneMaterial hm = scene_material(material_texels, ht.w);
  float hw = 1.0 - hit_uv.x - hit_uv.y;
  vec3 e = hw * irradiance[ht.x].rgb + hit_uv.x * irradiance[ht.y].rgb + hit_uv.y * irradiance[ht.z].rgb;
  float metallic = clamp(hm.emission_metallic.a, 0.0, 1.0);
  vec3 l0 = hm.emission_metallic.rgb + (1.0 - metallic) * hm.base_color_roughness.rgb * 0.31830989 * e * params.env_intensity;
  float roughness = clamp(hm.base_color_roughness.a, 0.0, 1.0);
  if ((kFlags & SGB_INDIRECT_FLAG_GLOSSY) != 0u && (roughness < SGB_GLOSSY_ROUGHNESS || metallic > 0.0)) {
    vec3 nh = hw * scene_vertex_normal(vertex_texels, ht.x) + hit_uv.x * scene_vertex_normal(vertex_texels, ht.y) +
              hit_uv.y * scene_vertex_normal(vertex_texels, ht.z);
    nh = sg_safe_normalize(nh, wo);
    if (dot(nh, wo) < 0.0) nh = -nh;  // two-sided, as the G-buffer
    vec2 ndf = sg_ndf_lobe(max(roughness * roughness, 1e-3));
    l0 += specular_toward(nh, wo, mix(vec3(0.04), hm.base_color_roughness.rgb, metallic), ndf.x, ndf.y, ht.xyz,
                          vec3(hw, hit_uv));
  }
  return l0;
}

#endif
