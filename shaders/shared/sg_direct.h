#ifndef SGB_SHARED_SG_DIRECT_H
#define SGB_SHARED_SG_DIRECT_H
// Layouts of the SG direct-lighting passes (issue 6; METHOD.md sections 1, 3.5 and 4):
//
// "vertex-visibility" (shaders/vertex_visibility.comp): per scene vertex and environment lobe k,
//   the baked SSDF (bake/visibility.h: signed angle to the nearest visibility boundary, positive
//   where visible) reconstructed from its PCA at two directions of the vertex's frame: the axis of
//   the lobe's product with the vertex's clamped-cosine SG (what diffuse shading integrates) and
//   the lobe's own axis (what specular shading uses). Depends on the scene, the bake, the lobes and
//   the environment's rotation only, so the renderer keeps it between frames.
// "sg-direct" (shaders/sg_direct.comp): per pixel of the G-buffer, the sum over the K lobes of
//   the lobe's product with the BRDF's SGs, each lobe shadowed by the SSDF interpolated across the
//   triangle with the barycentrics (signed angles interpolate without ghosting; the visible part of
//   a lobe around axis q is its hemispherical integral with cos = sin(SSDF(q)), METHOD 3.5).
//   Optionally (FrameSettings::traced_shadow_sharpness > 0) the lobes at least that sharp (a sun, the first 32 at most) are
//   shadowed instead by one ray per pixel toward the lobe's axis through the BVH ("sun-shadow",
//   shaders/sun_shadow.comp, into a bit mask): a per-pixel hard shadow where the per-vertex
//   visibility can only place the boundary to within a triangle.
#include "shared/camera.h"
#include "shared/common.h"
#include "shared/environment.h"

#define SGB_SG_DIRECT_GROUP_X 8
#define SGB_SG_DIRECT_GROUP_Y 8
#define SGB_VERTEX_VISIBILITY_GROUP 64

// Cosine modes (SgDirectParams::flags bits 0-1).
// sg-direct takes these flags as its specialization constant 0 (the variant is compiled in).
#define SGB_COSINE_PAPER 0u     // the clamped cosine as one SG (lambda 2.133, mu 1.17): leaks below the horizon
#define SGB_COSINE_ACCURATE 1u  // sg_clamped_cosine_accurate: no leak
#define SGB_SG_DIRECT_FLAG_COSINE_MASK 3u
#define SGB_SG_DIRECT_FLAG_SHADOWS 4u    // a vertex-visibility table is bound (else everything is visible)
#define SGB_SG_DIRECT_FLAG_SPECULAR 8u   // evaluate the GGX lobe (culled when no material is glossy)
#define SGB_SG_DIRECT_FLAG_TRACED 16u    // lobes are traced: read the sun-shadow pass's mask (else no such pass runs)
#define SGB_SG_DIRECT_FLAG_LOOKUP 32u    // write the indirect gather's lookup image (else a 1x1 stand-in is bound)
#define SGB_SG_DIRECT_FLAG_LAYERS 64u
#define SGB_SG_DIRECT_FLAG_BACKGROUND 128u  // tiles outside the geometry's screen rectangle: the background's outputs only    // write the diffuse, spec-lobe and spec-colour images (AOVs, glossy gather)

// frame.h kGlossyRoughness: below it (or with any metallic) a material's specular lobe is an SG.
#define SGB_GLOSSY_ROUGHNESS 0.6f

// Lobes broader than this (sharpness below it) get their diffuse visible part per vertex in the
// table (x), interpolated by sg-direct; sharper ones keep the signed angle, turned into the visible
// part per pixel. The lobe-axis entry (y, specular) is always the signed angle.
#define SGB_BROAD_LOBE_SHARPNESS 100.0f
// sg-direct reads each lobe's accurate clamped cosine (sg.h) from a per-lobe table of this many
// intervals over cos in [-1, 1], linear in between: the formula costs four exponentials per lobe
// and pixel (14 ms of the frame at 512x512 on lavapipe). Against the formula, the paper scene's
// direct light under the three maps differs by relMSE <= 5e-11 and mean relative 3e-7 (the sun,
// whose cosine turns over ~0.01, spans ~5 intervals there; max abs 1.2e-4).
#define SGB_COSINE_LUT_INTERVALS 1024u
// And each sharp lobe's visible part (shared/sg_visibility.h) as a function of
// z = sqrt(sharpness) * ssdf over [-SGB_VISIBLE_LUT_Z, SGB_VISIBLE_LUT_Z] (1 or 0 beyond, as
// visible_part's own cut), tabulated at the lobe's sharpness: the diffuse product's sharpness, which
// sg-direct passes, differs from it by at most the cosine SG's 2.133, under 2.2% for a sharp lobe.
#define SGB_VISIBLE_LUT_Z 5.0f

// The clamped cosine as one SG (Wang et al. 2009): max(dot(v, n), 0) ~ mu exp(lambda (dot(v, n) - 1)).
#define SGB_COSINE_SG_SHARPNESS 2.133f
#define SGB_COSINE_SG_AMPLITUDE 1.17f

// vertex-visibility bindings
#define SGB_VERTEX_VISIBILITY_BINDING_VERTICES 0      // SceneVertex[], read
#define SGB_VERTEX_VISIBILITY_BINDING_LOBES 1         // SgLightLobe[K], read
#define SGB_VERTEX_VISIBILITY_BINDING_VIS_MEAN 2      // float[T_v], read
#define SGB_VERTEX_VISIBILITY_BINDING_VIS_BASIS 3     // float[T_v][N_V] (a texel's N_V values together), read
#define SGB_VERTEX_VISIBILITY_BINDING_VIS_COEFFS 4    // float[V][N_V], read
#define SGB_VERTEX_VISIBILITY_BINDING_IRRADIANCE 6    // vec4[V]: the vertex's shadowed diffuse irradiance from all lobes
                                                      // (rgb, environment intensity not applied), written: what the
                                                      // indirect pass's object-space fallback shades a hit with
#define SGB_VERTEX_VISIBILITY_BINDING_TABLE 5         // vec2[V][K]: SSDF at (diffuse product axis, lobe axis), written (x: the visible part for broad lobes)

// sg-direct bindings
#define SGB_SG_DIRECT_BINDING_VERTICES 0     // SceneVertex[], read
#define SGB_SG_DIRECT_BINDING_TRIANGLES 1    // SceneTriangle[], read
#define SGB_SG_DIRECT_BINDING_MATERIALS 2    // SceneMaterial[], read
#define SGB_SG_DIRECT_BINDING_LOBES 3        // SgLightLobe[K], read
#define SGB_SG_DIRECT_BINDING_TABLE 4        // vec2[V][K] from vertex-visibility, read (a 16-byte dummy without shadows)
#define SGB_SG_DIRECT_BINDING_POSITION 5     // gbuffer-position, read
#define SGB_SG_DIRECT_BINDING_NORMAL 6       // gbuffer-normal, read
#define SGB_SG_DIRECT_BINDING_GEOMETRIC 7    // gbuffer-geometric, read
#define SGB_SG_DIRECT_BINDING_BARY 8         // gbuffer-barycentrics, read
#define SGB_SG_DIRECT_BINDING_BACKGROUND 9   // radiance from gbuffer (environment where nothing was hit), read
#define SGB_SG_DIRECT_BINDING_DIFFUSE 10     // rgba32f: diffuse direct radiance (rgb), a: 1 on geometry, written
#define SGB_SG_DIRECT_BINDING_SPEC_LOBE 11   // rgba32f: specular NDF lobe: xyz unit normal n_s, w: alpha (GGX), written
#define SGB_SG_DIRECT_BINDING_SPEC_COLOR 12  // rgba32f: rgb specular colour F0 (mix of 0.04 and base by metallic), a: specular occlusion, written
#define SGB_SG_DIRECT_BINDING_TOTAL 13       // rgba32f: total direct radiance (background where nothing was hit), written
#define SGB_SG_DIRECT_BINDING_SUN_MASK 14    // r32ui from sun-shadow: bit k set = traced lobe k occluded, read
// rgba32ui, written with SGB_SG_DIRECT_FLAG_LOOKUP: what the indirect gather's screen-space lookups
// read at a hit pixel, in one texel (one cache line instead of three images' lines, which bound the
// gather): x the float bits of the camera ray's distance to the surface (0: nothing hit), y the
// shading normal (camera-facing) octahedral as packSnorm2x16, z and w the diffuse direct radiance
// as half floats (r, g | b, 0; clamped to 65504).
#define SGB_SG_DIRECT_BINDING_LOOKUP 15
// RG32F texel buffer [2][lobe][SGB_COSINE_LUT_INTERVALS]: first (C(c_i), C(c_i+1) - C(c_i)) at
// c_i = -1 + 2 i / SGB_COSINE_LUT_INTERVALS, the accurate clamped cosine (sg.h) of each lobe; then
// the same of the visible part at z_i = (2 i / SGB_COSINE_LUT_INTERVALS - 1) SGB_VISIBLE_LUT_Z, read
#define SGB_SG_DIRECT_BINDING_COSINE_LUT 16

// sun-shadow bindings (push constants: SgDirectParams)
#define SGB_SUN_SHADOW_BINDING_LOBES 0       // SgLightLobe[K], read
#define SGB_SUN_SHADOW_BINDING_POSITION 1    // gbuffer-position, read
#define SGB_SUN_SHADOW_BINDING_GEOMETRIC 2   // gbuffer-geometric, read
#define SGB_SUN_SHADOW_BINDING_NODES 3       // usamplerBuffer, BVH nodes
#define SGB_SUN_SHADOW_BINDING_BVH_TRIS 4    // samplerBuffer, BVH triangles
#define SGB_SUN_SHADOW_BINDING_MASK 5        // r32ui, written

SGB_GPU_BEGIN
// One environment lobe: radiance(v) = amplitude exp(sharpness (dot(v, axis) - 1)), axis in the
// environment map's own frame (the passes apply the rotation).
// The most lobes a frame takes: the lobes are a uniform buffer of this many (64 KiB, the least
// maxUniformBufferRange Vulkan guarantees is 16 KiB but lavapipe's and desktop GPUs' is 64 KiB),
// so that every lane reads the same lobe with one load instead of a load per lane.
#define SGB_MAX_LIGHT_LOBES 1024

struct SgLightLobe {
  vec4 axis_sharpness;  // xyz unit axis, w sharpness
  vec4 amplitude;       // rgb radiance at the axis, a: 20 + log(max(sharpness, 1)) (the accurate mode's skip test; FrameRenderer::set_light_lobes)
  vec4 cosine0;         // sg_clamped_cosine_constants(sharpness): filled by FrameRenderer::set_light_lobes
  vec4 cosine1;
};

struct VertexVisibilityParams {
  EnvironmentLookup env;    // rotation (and intensity, unused here)
  uint vertex_count;
  uint lobe_count;
  uint resolution;          // R_v
  uint terms;               // N_V
  uint lobe_axis;           // 1: also the SSDF at the lobe's own axis (for specular lobes); 0: .y left 0
  uint cosine;              // SGB_COSINE_PAPER or SGB_COSINE_ACCURATE (for the irradiance)
  uint pad1;
  uint pad2;
};

struct SgDirectParams {
  CameraRays camera;
  EnvironmentLookup env;    // rotation and intensity
  uint width;
  uint height;
  uint lobe_count;
  uint tile_x;              // this dispatch's first tile (SGB_SG_DIRECT_GROUP_X x _Y pixels): work group (i, j)
  uint tile_y;              //   covers tile (tile_x + i, tile_y + j). (The variant is specialization constant 0.)
  uint traced_count;        // the lobes are ordered by sharpness, sharpest first: [0, traced_count) are traced (at most 32)
  uint sharp_end;           // [traced_count, sharp_end): sharpness >= SGB_BROAD_LOBE_SHARPNESS; the rest are broad
  uint pad2;
};
SGB_GPU_END
SGB_CHECK_SIZE(sgb::gpu::SgLightLobe, 64)
SGB_CHECK_SIZE(sgb::gpu::VertexVisibilityParams, 64)
SGB_CHECK_SIZE(sgb::gpu::SgDirectParams, 128)

#endif
