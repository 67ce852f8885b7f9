#version 460
// indirect-gather: one-bounce indirect light by importance-sampled gathering through the bake's
// PCA distance maps and screen-space lookups (layout and meaning: shared/indirect.h).
#extension GL_GOOGLE_include_directive : require

#include "shared/gbuffer.h"
#include "shared/hemisphere.h"
#include "shared/indirect.h"
#include "shared/sg_direct.h"  // SGB_GLOSSY_ROUGHNESS
#include "shared/sg.h"
#include "lib/gltf_brdf.glsl"
#include "lib/sg_specular.glsl"
#include "lib/scene_texels.glsl"
#include "lib/sg_visibility.glsl"
#include "lib/environment.glsl"
#include "lib/camera.glsl"
#include "lib/screen_tiles.glsl"
#include "lib/antialias.glsl"

layout(local_size_x = SGB_INDIRECT_GROUP_X, local_size_y = SGB_INDIRECT_GROUP_Y) in;
layout(constant_id = SGB_INDIRECT_SPEC_OCTETS) const uint kOctets = 6u;
layout(constant_id = SGB_INDIRECT_SPEC_FLAGS) const uint kFlags = 0u;
const bool kFallback = (kFlags & SGB_INDIRECT_FLAG_FALLBACK) != 0u;
const bool kDeferred = (kFlags & (SGB_INDIRECT_FLAG_FALLBACK | SGB_INDIRECT_FLAG_DEFERRED | SGB_INDIRECT_FLAG_TRACE_ALL)) ==
                       (SGB_INDIRECT_FLAG_FALLBACK | SGB_INDIRECT_FLAG_DEFERRED);
const bool kTraceAll = (kFlags & SGB_INDIRECT_FLAG_TRACE_ALL) != 0u;
const bool kExact = (kFlags & SGB_INDIRECT_FLAG_EXACT) != 0u;
// (One comparison each, no &&: glslang turns && of specialization constants into branches.)
const bool kGlossySampling = (kFlags & (SGB_INDIRECT_FLAG_GLOSSY | SGB_INDIRECT_FLAG_COSINE_ONLY)) == SGB_INDIRECT_FLAG_GLOSSY;
const bool kUniform = (kFlags & SGB_INDIRECT_FLAG_UNIFORM) != 0u;
const bool kStoreIndirect = (kFlags & SGB_INDIRECT_FLAG_COMBINED_ONLY) == 0u;
const bool kBackground = (kFlags & SGB_INDIRECT_FLAG_BACKGROUND) != 0u;

layout(binding = SGB_INDIRECT_BINDING_VERTICES) uniform samplerBuffer vertex_texels;
layout(binding = SGB_INDIRECT_BINDING_TRIANGLES) uniform usamplerBuffer triangle_texels;
layout(binding = SGB_INDIRECT_BINDING_MATERIALS) uniform samplerBuffer material_texels;
// A texel's row (shared/indirect.h): its N_D basis values as signed bytes, then the mean and the
// bytes' scale, read as kRowTexels uvec4s. A vertex's N_D coefficients: half floats padded to a
// multiple of 8, read as kOctets uvec4s.
layout(binding = SGB_INDIRECT_BINDING_ROWS) uniform usamplerBuffer map_rows;
layout(binding = SGB_INDIRECT_BINDING_COEFFS) uniform usamplerBuffer map_coeffs;
layout(binding = SGB_INDIRECT_BINDING_POSITION, rgba32f) uniform readonly image2D g_position;
layout(binding = SGB_INDIRECT_BINDING_NORMAL, rgba32f) uniform readonly image2D g_normal;
layout(binding = SGB_INDIRECT_BINDING_GEOMETRIC, rgba32f) uniform readonly image2D g_geometric;
layout(binding = SGB_INDIRECT_BINDING_BARY, rgba32f) uniform readonly image2D g_bary;
layout(binding = SGB_INDIRECT_BINDING_LOOKUP, rgba32ui) uniform readonly uimage2D screen_lookup;
layout(binding = SGB_INDIRECT_BINDING_DIRECT, rgba32f) uniform readonly image2D direct_total;
layout(binding = SGB_INDIRECT_BINDING_INDIRECT, rgba32f) uniform writeonly image2D out_indirect;
layout(binding = SGB_INDIRECT_BINDING_COMBINED, rgba32f) uniform writeonly image2D out_combined;
layout(std430, binding = SGB_INDIRECT_BINDING_IRRADIANCE) readonly buffer Irradiance { vec4 irradiance[]; };
layout(binding = SGB_INDIRECT_BINDING_NODES) uniform usamplerBuffer bvh_node_texels;
layout(binding = SGB_INDIRECT_BINDING_BVH_TRIS) uniform samplerBuffer bvh_triangle_texels;
layout(std140, binding = SGB_INDIRECT_BINDING_LOBES) uniform Lobes { SgLightLobe lobes[SGB_MAX_LIGHT_LOBES]; };
layout(binding = SGB_INDIRECT_BINDING_TABLE) uniform samplerBuffer vis_table;
layout(binding = SGB_INDIRECT_BINDING_SPEC_LOBE, rgba32f) uniform readonly image2D direct_spec_lobe;
layout(binding = SGB_INDIRECT_BINDING_SPEC_COLOR, rgba32f) uniform readonly image2D direct_spec_color;
layout(std430, binding = SGB_INDIRECT_BINDING_QUEUE) buffer Queue { uvec4 queue_header; uvec4 queue[]; };
layout(binding = SGB_INDIRECT_BINDING_MASK, r32ui) uniform writeonly uimage2D out_mask;
// The screen's G-buffer at q (the glossy re-evaluation): the pixel's own images, except for the
// stacked antialiasing sub-samples (shared/antialias.h), whose x_k are looked up on the base frame.
layout(binding = SGB_INDIRECT_BINDING_SCREEN_GEOMETRIC, rgba32f) uniform readonly image2D screen_geometric;
layout(binding = SGB_INDIRECT_BINDING_SCREEN_BARY, rgba32f) uniform readonly image2D screen_bary;
layout(push_constant, std430) uniform Params { IndirectParams params; };

#define SGB_BVH_GROUP_SIZE (SGB_INDIRECT_GROUP_X * SGB_INDIRECT_GROUP_Y)
#include "lib/bvh.glsl"

#include "lib/indirect_shading.glsl"

// f cos / pdf of sample direction l: the glTF BRDF (diffuse under the dielectric layer plus the
// exact GGX D V F) over the sampling pdf (cosine cos / pi, uniform 1 / (2 pi), or the glossy
// mixture's with the warped NDF's vMF).
// (Written with few divisions: lavapipe's divider, not its adders, limits this loop. The half
// vector by one reciprocal square root; D V, gltf_brdf.glsl's ggx_ndf times smith_visibility, by
// one division.)
vec3 sample_throughput(vec3 l, vec3 v, vec3 n, float n_dot_v, vec3 f0, vec3 diffuse_albedo, float alpha, float p_spec,
                       SgWarpedNdf warp) {
  vec3 vl = v + l;
  float vl2 = dot(vl, vl);
  vec3 hv = vl2 > 1e-30 ? vl * inversesqrt(vl2) : n;
  float n_dot_l = max(dot(n, l), 0.0);
  float n_dot_h = clamp(dot(n, hv), 0.0, 1.0);
  float v_dot_h = clamp(dot(v, hv), 0.0, 1.0);
  float a2 = alpha * alpha;
  float denom = n_dot_h * n_dot_h * (a2 - 1.0) + 1.0;
  float smith = n_dot_l * sqrt(n_dot_v * n_dot_v * (1.0 - a2) + a2) + n_dot_v * sqrt(n_dot_l * n_dot_l * (1.0 - a2) + a2);
  float dv = smith > 0.0 ? (a2 * 0.15915494) / (denom * denom * smith) : 0.0;  // a2 / pi / denom^2 * 0.5 / smith
  vec3 f = (vec3(1.0) - schlick(vec3(0.04), v_dot_h)) * diffuse_albedo + schlick(f0, v_dot_h) * dv;
  float weight = kUniform ? 6.28318531 * n_dot_l : 3.14159265;
  if (kGlossySampling && p_spec > 0.0) {
    float p_hemi = kUniform ? 0.15915494 : n_dot_l * 0.31830989;
    float pdf = p_spec * sg_vmf_pdf(l, warp.axis, warp.sharpness) + (1.0 - p_spec) * p_hemi;
    weight = pdf > 0.0 ? n_dot_l / pdf : 0.0;
  }
  return f * weight;
}

vec4 unpack_low(uvec4 h) { return vec4(unpackHalf2x16(h.x), unpackHalf2x16(h.y)); }
vec4 unpack_high(uvec4 h) { return vec4(unpackHalf2x16(h.z), unpackHalf2x16(h.w)); }
// Four signed bytes, the lowest first (sign-extended by the arithmetic shift).
vec4 unpack_bytes(uint w) { return vec4((ivec4(w) << ivec4(24, 16, 8, 0)) >> 24); }

const uint kWords = 2u * kOctets;                // a row's basis words, four values each
const uint kRowTexels = (kWords + 2u + 3u) / 4u;  // then the mean and the scale, padded to uvec4s

// The coefficients a reconstruction reads: the pixel's interpolated ones (fast), a vertex's (exact).
vec4 coeff[2u * kOctets];

// A texel's row, fetched one stage before the reconstruction that reads it (the fast variant
// fetches the next sample's row before it finishes the current sample).
uvec4 row[kRowTexels];
void fetch_row(uint t) {
  for (uint r = 0u; r < kRowTexels; ++r) row[r] = texelFetch(map_rows, int(t * kRowTexels + r));
}

// The fetched row's encoded distance: its mean plus its basis values against the coefficients in
// coeff (word w against coeff[w]).
float row_distance() {
  vec4 acc = vec4(0.0);  // fma: lavapipe fuses only what is written as fma
  float mean = 0.0, scale = 0.0;
  for (uint r = 0u; r < kRowTexels; ++r)
    for (uint i = 0u; i < 4u; ++i) {
      uint w = 4u * r + i;
      if (w < kWords) acc = fma(unpack_bytes(row[r][i]), coeff[w], acc);
      else if (w == kWords) mean = uintBitsToFloat(row[r][i]);
      else if (w == kWords + 1u) scale = uintBitsToFloat(row[r][i]);
    }
  return mean + scale * ((acc.x + acc.y) + (acc.z + acc.w));
}

uint pcg_hash(uint v) {
  uint state = v * 747796405u + 2891336453u;
  uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
  return (word >> 22u) ^ word;
}
float unit_float(uint h) { return float(h >> 8u) * (1.0 / 16777216.0); }

// The pixel's state, set once in main; both stages of every sample read it.
ivec2 pixel;
uint pixel_id, seed_id, tri;  // the pixel (the queue's), the id its sample sequence is seeded with
vec3 x, n, ng, v;
float n_dot_v;
vec3 f0, diffuse_albedo;
float alpha;
float p_spec;
SgWarpedNdf warp;
mat3 shading, to_local;
uvec3 corner;
vec3 corner_w;
mat3 corner_frame[3];
vec2 shift;
vec3 cam_right, cam_up, cam_fwd;
vec2 inv_size, cam_offset;
float inv_right2, inv_up2;
float inv_samples;

// Point k of the pixel's N_s points on the unit square: the Hammersley set (k + 1/2) / N_s against
// the radical inverse of k, shifted by the pixel's random offset modulo 1 (Cranley-Patterson
// rotation): every point is uniform on the square, and the set stays stratified.
vec2 square_sample(uint k, vec2 shift) {
  vec2 u = vec2((float(k) + 0.5) * inv_samples, float(bitfieldReverse(k)) * 2.3283064e-10) + shift;
  return u - floor(u);
}

// A sample between its two stages: its direction, the hit distance, the hit's pixel.
struct GatherSample {
  vec3 l;
  float d;
  ivec2 q;
  bool live;       // above the surface, and the maps (or the ray) found a hit: it may carry light
  bool on_screen;  // x_k projects inside the screen: its lookup texel is read
  uint hit_tri;    // the traced hit (SGB_BVH_INVALID: not traced yet)
  vec2 hit_uv;
};

// Stage 1 of sample k: its direction (and, fast variant, its map texel's row fetched).
GatherSample prepare_direction(uint k) {
  GatherSample s;
  s.q = ivec2(0);
  s.on_screen = false;
  s.hit_tri = SGB_BVH_INVALID;
  s.hit_uv = vec2(0.0);
  s.d = -1.0;
  vec2 sq = square_sample(k, shift);
  // Cosine-weighted: the concentric disk lifted to the hemisphere (Malley). Its texel follows
  // without inverse trigonometry: the equal-area map's disk point l.xy / sqrt(1 + z) has the
  // disk point's angle, and the concentric map is radially linear, so the map coordinate is
  // the square point pulled toward the centre by 1 / sqrt(1 + z). Uniform: the equal-area map
  // itself, whose coordinate is the square point.
  vec3 local;
  vec2 map_s;
  if (kUniform) {
    local = sgb_hemisphere_direction(sq);
    map_s = sq;
  } else {
    vec2 dk = sgb_square_to_disk(sq);
    local = vec3(dk, sqrt(max(1.0 - dot(dk, dk), 0.0)));
    map_s = 0.5 + (sq - 0.5) * inversesqrt(1.0 + local.z);
  }
  s.l = shading * local;
  // Glossy pixels: with probability p_spec from the BRDF's SG lobe (the warped NDF, vMF
  // sampling) instead; every sample is weighted by the mixture's pdf (one-sample balance
  // heuristic), so both halves stay unbiased.
  if (kGlossySampling && p_spec > 0.0) {
    uint h = pcg_hash(seed_id ^ pcg_hash(k * 0x9E3779B9u + params.seed));
    if (unit_float(pcg_hash(h ^ 0x68E31DA4u)) < p_spec) {
      s.l = sg_sample_vmf(warp.axis, warp.sharpness, vec2(unit_float(h), unit_float(pcg_hash(h))));
      local = to_local * s.l;
      map_s = sgb_hemisphere_coordinate(local);
    }
  }
  // Below the surface: no light reflected, no baked distance.
  s.live = local.z > 0.0;
  if (!kTraceAll && !kExact) {
    uint R = params.resolution;
    uvec2 texel = min(uvec2(map_s * float(R)), uvec2(R - 1u));
    fetch_row(texel.y * R + texel.x);
  }
  return s;
}

// Stage 2: its hit distance from the maps (or the BVH), and where x_k = x + d l lands on the
// screen.
void prepare_hit(inout GatherSample s) {
  uint R = params.resolution;
  if (kTraceAll) {
    float t_max = 1.0 / 0.0;
    vec3 origin = sgb_offset_ray_origin(x, dot(ng, s.l) >= 0.0 ? ng : -ng);
    s.hit_tri = sgb_trace(sgb_make_ray_query(origin, s.l, 0.0), t_max, s.hit_uv, tri, false);
    s.d = s.hit_tri == SGB_BVH_INVALID ? -1.0 : t_max;
  } else if (kExact) {
    // Three reconstructions, each in its vertex's own frame; encoded values interpolated.
    float y = 0.0, wsum = 0.0;
    for (int i = 0; i < 3; ++i) {
      vec3 li = corner_frame[i] * s.l;
      if (li.z <= 0.0 || corner_w[i] <= 0.0) continue;
      uvec2 ti = min(uvec2(sgb_hemisphere_coordinate(li) * float(R)), uvec2(R - 1u));
      for (uint j = 0u; j < kOctets; ++j) {
        uvec4 h = texelFetch(map_coeffs, int(corner[i] * kOctets + j));
        coeff[2u * j] = unpack_low(h);
        coeff[2u * j + 1u] = unpack_high(h);
      }
      fetch_row(ti.y * R + ti.x);
      y += corner_w[i] * row_distance();
      wsum += corner_w[i];
    }
    // Outside every vertex's hemisphere: no distance.
    s.d = wsum > 0.0 ? sgb_decode_distance(y / wsum, params.distance_scale, params.miss_below) : -1.0;
  } else {
    s.d = sgb_decode_distance(row_distance(), params.distance_scale, params.miss_below);
  }
  s.live = s.live && s.d >= 0.0;  // escapes: that light is direct
  // Project x_k to the screen (inverse of sgb_camera_direction).
  vec3 dir = x + s.d * s.l - params.camera.eye.xyz;
  float z = dot(dir, cam_fwd);
  if (z > 0.0) {
    float iz = 1.0 / z;
    float ndc_x = dot(dir, cam_right) * (iz * inv_right2), ndc_y = -dot(dir, cam_up) * (iz * inv_up2);
    // The screen's pixel q whose sample (at the camera's sub-pixel offset) is nearest.
    s.q = ivec2(floor((vec2(ndc_x, ndc_y) * 0.5 + 0.5) * vec2(params.width, params.screen_height) - cam_offset));
    s.on_screen = s.q.x >= 0 && s.q.y >= 0 && s.q.x < int(params.width) && s.q.y < int(params.screen_height);
  }
}

// Stage 3 of sample k: the screen lookup's verdict on the texel lk read at s.q, the fallback, the
// sum.
void finish_sample(uint k, GatherSample s, uvec4 lk, inout vec3 sum, inout uint lost, inout uint fell_back,
                   inout uint queued) {
  if (!s.live) return;
  vec3 l = s.l;
  float d = s.d;
  vec3 xk = x + d * l;
  bool found = false;
  vec3 radiance = vec3(0.0);
  if (s.on_screen) {
    // One texel (sg-direct's lookup image): the surface's distance along q's camera ray (0
    // where nothing was hit), its normal and its diffuse direct light.
    ivec2 q = s.q;
    float tq = uintBitsToFloat(lk.x);
    // q's camera ray (sgb_camera_direction's) and the texel's normal (sgb_oct_decode's), each
    // normalised by one reciprocal square root; the facing test needs no unit normal.
    vec2 ndc = (vec2(q) + 0.5 + cam_offset) * inv_size * 2.0 - 1.0;
    vec3 ray = cam_fwd + ndc.x * cam_right - ndc.y * cam_up;
    vec3 pk = params.camera.eye.xyz + (tq * inversesqrt(dot(ray, ray))) * ray;
    vec2 e = unpackSnorm2x16(lk.y);
    vec3 nk = vec3(e, 1.0 - abs(e.x) - abs(e.y));
    if (nk.z < 0.0) nk.xy = (1.0 - abs(nk.yx)) * sgb_oct_sign(nk.xy);
    vec3 to_x = x - pk, off = pk - xk;
    float facing = dot(nk, to_x), tolerance = params.depth_tolerance * d + 1e-4;
    // |pk - xk| <= tolerance, and nk.to_x > 1e-3 |nk| |to_x|, without square roots.
    if (tq > 0.0 && dot(off, off) <= tolerance * tolerance && facing > 0.0 &&
        facing * facing > 1e-6 * dot(nk, nk) * dot(to_x, to_x)) {
      found = true;
      radiance = vec3(unpackHalf2x16(lk.z), unpackHalf2x16(lk.w).x);
      // A glossy hit's specular light depends on the direction: re-evaluated from the stored SG
      // parameters (sg-direct's specLobe and specColor) for x_k -> x, not read as stored.
      if ((kFlags & SGB_INDIRECT_FLAG_GLOSSY) != 0u) {
        vec4 lobe = imageLoad(direct_spec_lobe, q);
        if (lobe.w > 0.0) {
          vec4 color = imageLoad(direct_spec_color, q);
          uvec4 qt = scene_triangle(triangle_texels, floatBitsToUint(imageLoad(screen_geometric, q).w));
          vec2 quv = imageLoad(screen_bary, q).xy;
          radiance += specular_toward(lobe.xyz, normalize(x - pk), color.rgb, lobe.w, color.a, qt.xyz,
                                      vec3(1.0 - quv.x - quv.y, quv));
        }
      }
    }
  }
  if (kDeferred && !found) {
    // Queued for indirect-fallback with its throughput; traced there with every lane busy.
    ++fell_back;
    queued |= 1u << k;
    uint i = atomicAdd(queue_header.x, 1u);
    vec3 t = sample_throughput(l, v, n, n_dot_v, f0, diffuse_albedo, alpha, p_spec, warp) * inv_samples;
    queue[i] = uvec4((pixel_id << 5u) | k, packSnorm2x16(sgb_oct_encode(l)), packHalf2x16(t.rg), packHalf2x16(vec2(t.b, 0.0)));
    return;
  }
  if (kFallback && !found) {
    uint hit_tri = s.hit_tri;
    vec2 hit_uv = s.hit_uv;
    if (hit_tri == SGB_BVH_INVALID) {
      float t_max = 1.0 / 0.0;
      vec3 origin = sgb_offset_ray_origin(x, dot(ng, l) >= 0.0 ? ng : -ng);
      hit_tri = sgb_trace(sgb_make_ray_query(origin, l, 0.0), t_max, hit_uv, tri, false);
    }
    ++fell_back;
    if (hit_tri == SGB_BVH_INVALID) return;  // the maps said hit, the ray escapes
    radiance = object_space_radiance(hit_tri, hit_uv, -l);
    found = true;
  }
  if (!found) {
    ++lost;
    return;
  }
  sum += radiance * sample_throughput(l, v, n, n_dot_v, f0, diffuse_albedo, alpha, p_spec, warp);
}

uvec4 lookup_texel(GatherSample s) {
  uvec4 lk = uvec4(0u);
  if (s.live && s.on_screen) lk = imageLoad(screen_lookup, s.q);
  return lk;
}

void shade() {
  pixel = sgb_tile_pixel(uvec2(params.tile_x, params.tile_y), uvec2(SGB_INDIRECT_GROUP_X, SGB_INDIRECT_GROUP_Y));
  if (pixel.x >= int(params.width) || pixel.y >= int(params.height)) return;
  // Deferred, indirect-resolve writes direct + indirect; here only the screen's part.
  vec4 direct = kDeferred ? vec4(0.0) : imageLoad(direct_total, pixel);
  if (kBackground) {  // a tile no triangle projects to: what the background gets below
    if (kDeferred) imageStore(out_mask, pixel, uvec4(0u));
    if (kStoreIndirect) imageStore(out_indirect, pixel, vec4(0.0));
    if (!kDeferred) imageStore(out_combined, pixel, direct);
    return;
  }
  vec4 ng_tri = imageLoad(g_geometric, pixel);
  vec4 bary = imageLoad(g_bary, pixel);
  // Nothing to gather on the background (a: 0), nor where the pixel sees a triangle's back
  // (bary.z; a: 1): the bake's hemispheres face the vertex normals, the G-buffer's normal is their
  // normalised interpolation turned toward the camera, so there the pixel sees the unbaked side.
  // Those lanes run no sample (lavapipe runs both sides of a branch, and every image store is a
  // loop over the lanes: one exit, one set of stores).
  tri = floatBitsToUint(ng_tri.w);
  bool gather = tri != SGB_BVH_INVALID && bary.z <= 0.5;
  float idle_share = tri == SGB_BVH_INVALID ? 0.0 : 1.0;
  if (!gather) tri = 0u;
  ng = ng_tri.xyz;
  x = imageLoad(g_position, pixel).xyz;
  n = imageLoad(g_normal, pixel).xyz;
  vec2 uv = bary.xy;
  float w0 = 1.0 - uv.x - uv.y;
  uvec4 st = scene_triangle(triangle_texels, tri);
  SceneMaterial m = scene_material(material_texels, st.w);
  vec3 base = m.base_color_roughness.rgb;
  float roughness = clamp(m.base_color_roughness.a, 0.0, 1.0);
  float metallic = clamp(m.emission_metallic.a, 0.0, 1.0);
  alpha = max(roughness * roughness, 1e-3);
  f0 = mix(vec3(0.04), base, metallic);
  diffuse_albedo = (1.0 - metallic) * base * 0.31830989;
  v = sg_safe_normalize(params.camera.eye.xyz - x, n);
  n_dot_v = max(dot(n, v), 1e-4);
  // Glossy materials (as sg-direct's: roughness < SGB_GLOSSY_ROUGHNESS or any metallic) also
  // sample their specular lobe: the GGX NDF as an SG warped to the incident domain.
  p_spec = 0.0;
  warp = SgWarpedNdf(n, 1.0);
  if (kGlossySampling && (roughness < SGB_GLOSSY_ROUGHNESS || metallic > 0.0)) {
    p_spec = 0.5;
    warp = sg_warp_ndf(n, v, n_dot_v, sg_ndf_lobe(alpha).x);
  }

  // The fast variant interpolates the three vertices' coefficients once; its map frame is the
  // interpolated vertex normal's, n. The exact variant needs the three vertex frames instead.
  uint c0 = st.x * kOctets, c1 = st.y * kOctets, c2 = st.z * kOctets;
  if (!kTraceAll && !kExact)
    for (uint j = 0u; j < kOctets; ++j) {
      uvec4 h0 = texelFetch(map_coeffs, int(c0 + j)), h1 = texelFetch(map_coeffs, int(c1 + j)),
            h2 = texelFetch(map_coeffs, int(c2 + j));
      coeff[2u * j] = w0 * unpack_low(h0) + uv.x * unpack_low(h1) + uv.y * unpack_low(h2);
      coeff[2u * j + 1u] = w0 * unpack_high(h0) + uv.x * unpack_high(h1) + uv.y * unpack_high(h2);
    }
  shading = sgb_vertex_frame(n);
  to_local = transpose(shading);
  corner = st.xyz;
  corner_w = vec3(w0, uv.x, uv.y);
  if (kExact && !kTraceAll)
    for (int i = 0; i < 3; ++i) corner_frame[i] = transpose(sgb_vertex_frame(scene_vertex_normal(vertex_texels, corner[i])));

  cam_right = params.camera.right.xyz;
  cam_up = params.camera.up.xyz;
  cam_fwd = params.camera.forward.xyz;
  inv_size = 1.0 / vec2(params.width, params.screen_height);
  cam_offset = vec2(params.camera.right.w, params.camera.up.w);
  inv_right2 = 1.0 / dot(cam_right, cam_right);
  inv_up2 = 1.0 / dot(cam_up, cam_up);
  // In the antialiasing stack the slot's uncompacted position (shared/antialias.h), so that a
  // pixel's sub-sample gathers the same samples whichever pixels are listed.
  uint stack_id = floatBitsToUint(bary.w);
  pixel_id = uint(pixel.y) * params.width + uint(pixel.x);
  seed_id = stack_id != 0u ? stack_id - 1u : pixel_id;
  uint ph = pcg_hash(seed_id ^ pcg_hash(params.seed));
  shift = vec2(unit_float(ph), unit_float(pcg_hash(ph)));
  vec3 sum = vec3(0.0);
  uint lost = 0u, fell_back = 0u, queued = 0u;
  inv_samples = 1.0 / float(params.samples);
  // Software-pipelined: sample k's lookup texel is read, then sample k + 1's row, and only then is
  // sample k finished and sample k + 1's distance reconstructed, so that both reads' cache misses
  // overlap work instead of stalling the instruction that needs them.
  uint samples = gather ? params.samples : 0u;
  GatherSample cur = prepare_direction(0u);
  prepare_hit(cur);
  for (uint k = 0u; k + 1u < samples; ++k) {
    uvec4 lk = lookup_texel(cur);
    GatherSample next = prepare_direction(k + 1u);
    finish_sample(k, cur, lk, sum, lost, fell_back, queued);
    prepare_hit(next);
    cur = next;
  }
  if (samples > 0u) finish_sample(samples - 1u, cur, lookup_texel(cur), sum, lost, fell_back, queued);
  vec3 indirect = sum * inv_samples;
  if (kDeferred) imageStore(out_mask, pixel, uvec4(queued));
  // a: the share of samples that fell back (with the fallback) or were lost (paper mode).
  if (kStoreIndirect)
    imageStore(out_indirect, pixel, vec4(indirect, gather ? float(kFallback ? fell_back : lost) * inv_samples : idle_share));
  if (!kDeferred) imageStore(out_combined, pixel, vec4(direct.rgb + indirect, direct.a));
}

void main() {
  ivec2 pixel = sgb_tile_pixel(uvec2(params.tile_x, params.tile_y), uvec2(SGB_INDIRECT_GROUP_X, SGB_INDIRECT_GROUP_Y));
  bool skipped = SGB_AA_SLOT_SKIPPED(g_geometric, pixel);
  // A skipped tile's mask is read by indirect-resolve: no samples queued.
  if (kDeferred && skipped) imageStore(out_mask, pixel, uvec4(0u));
  for (uint once = skipped ? 1u : 0u; once < 1u; ++once) shade();
}
