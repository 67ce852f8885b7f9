#version 460
// indirect-denoise-<k>: one a-trous iteration over the demodulated indirect light (layout, weights
// and meaning: shared/denoise.h; engine/passes/denoise_pass.h).
#extension GL_GOOGLE_include_directive : require

#include "shared/bvh.h"
#include "shared/gbuffer.h"
#include "shared/antialias.h"
#include "shared/denoise.h"
#include "lib/scene_texels.glsl"

layout(local_size_x = SGB_DENOISE_GROUP_X, local_size_y = SGB_DENOISE_GROUP_Y) in;

layout(binding = SGB_DENOISE_BINDING_SOURCE, rgba32f) uniform readonly image2D source;
layout(binding = SGB_DENOISE_BINDING_POSITION, rgba32f) uniform readonly image2D g_position;
layout(binding = SGB_DENOISE_BINDING_NORMAL, rgba32f) uniform readonly image2D g_normal;
layout(binding = SGB_DENOISE_BINDING_GEOMETRIC, rgba32f) uniform readonly image2D g_geometric;
layout(binding = SGB_DENOISE_BINDING_TRIANGLES) uniform usamplerBuffer triangle_texels;
layout(binding = SGB_DENOISE_BINDING_MATERIALS) uniform samplerBuffer material_texels;
layout(binding = SGB_DENOISE_BINDING_DIRECT, rgba32f) uniform readonly image2D direct_total;
layout(binding = SGB_DENOISE_BINDING_OUT, rgba32f) uniform writeonly image2D out_image;
layout(binding = SGB_DENOISE_BINDING_COMBINED, rgba32f) uniform writeonly image2D out_combined;
layout(binding = SGB_DENOISE_BINDING_VARIANCE_IN, r32f) uniform readonly image2D variance_in;
layout(binding = SGB_DENOISE_BINDING_VARIANCE_OUT, r32f) uniform writeonly image2D variance_out;
layout(push_constant, std430) uniform Params { DenoiseParams params; };


// The colour the indirect light is divided by: the base colour, kept away from 0 so that a black
// material's (tiny) indirect light does not blow up.
vec3 albedo_of(uint tri) {
  uvec4 st = scene_triangle(triangle_texels, tri);
  SceneMaterial m = scene_material(material_texels, st.w);
  return max(m.base_color_roughness.rgb, vec3(0.02));
}

float luminance(vec3 c) { return dot(c, vec3(0.2126, 0.7152, 0.0722)); }

bool shows_geometry(uint tri) { return tri != SGB_BVH_INVALID && tri != SGB_AA_SKIPPED; }

void main() {
  ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= int(params.width) || p.y >= int(params.height)) return;
  const bool first = (params.flags & SGB_DENOISE_FLAG_FIRST) != 0u;
  const bool last = (params.flags & SGB_DENOISE_FLAG_LAST) != 0u;
  const bool use_luminance = (params.flags & SGB_DENOISE_FLAG_LUMINANCE) != 0u;
  const ivec2 size = ivec2(params.width, params.height);
  vec4 src_p = imageLoad(source, p);
  float share = src_p.a;  // the gather's share of failed lookups (an AOV), passed through
  uint tri_p = floatBitsToUint(imageLoad(g_geometric, p).w);
  vec3 result = src_p.rgb;
  float variance = 0.0;
  vec3 albedo_p = vec3(1.0);
  if (shows_geometry(tri_p)) {
    vec3 x_p = imageLoad(g_position, p).xyz, n_p = imageLoad(g_normal, p).xyz;
    albedo_p = albedo_of(tri_p);
    vec3 c_p = first ? src_p.rgb / albedo_p : src_p.rgb;
    float l_p = luminance(c_p);
    // The variance of the source's luminance here: from the 3x3 neighbourhood (first), else the
    // last iteration's filtered estimate.
    float var_p = 0.0;
    if (first && use_luminance) {
      float s1 = 0.0, s2 = 0.0, sw = 0.0;
      for (int j = -1; j <= 1; ++j)
        for (int i = -1; i <= 1; ++i) {
          ivec2 q = clamp(p + ivec2(i, j), ivec2(0), size - 1);
          uint tri_q = floatBitsToUint(imageLoad(g_geometric, q).w);
          if (!shows_geometry(tri_q)) continue;
          vec3 n_q = imageLoad(g_normal, q).xyz;
          float w = pow(max(dot(n_p, n_q), 0.0), params.normal_power);
          float l = luminance(imageLoad(source, q).rgb / albedo_of(tri_q));
          s1 += w * l;
          s2 += w * l * l;
          sw += w;
        }
      var_p = sw > 0.0 ? max(s2 / sw - (s1 / sw) * (s1 / sw), 0.0) : 0.0;
    } else if (use_luminance) {
      var_p = imageLoad(variance_in, p).x;
    }
    const float h[2] = float[2](0.5, 0.25);  // the B-spline [1/4 1/2 1/4]
    vec3 sum = vec3(0.0);
    float sum_w = 0.0, sum_var = 0.0;
    float inv_sigma_l = 1.0 / (params.luminance_sigma * sqrt(var_p) + 1e-4);
    for (int j = -1; j <= 1; ++j)
      for (int i = -1; i <= 1; ++i) {
        ivec2 q = p + ivec2(i, j) * int(params.step);
        if (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, size))) continue;
        uint tri_q = floatBitsToUint(imageLoad(g_geometric, q).w);
        if (!shows_geometry(tri_q)) continue;
        vec3 x_q = imageLoad(g_position, q).xyz, n_q = imageLoad(g_normal, q).xyz;
        vec3 c_q = imageLoad(source, q).rgb;
        if (first) c_q /= albedo_of(tri_q);
        vec3 d = x_q - x_p;
        float len = length(d);
        float t = len > 0.0 ? abs(dot(n_p, d)) / (len * params.plane_sigma) : 0.0;
        float w = h[abs(i)] * h[abs(j)] * pow(max(dot(n_p, n_q), 0.0), params.normal_power) * exp(-t * t);
        if (use_luminance) w *= exp(-abs(luminance(c_q) - l_p) * inv_sigma_l);
        float var_q = first || !use_luminance ? var_p : imageLoad(variance_in, q).x;
        sum += w * c_q;
        sum_w += w;
        sum_var += w * w * var_q;
      }
    // The centre tap has weight h0^2 > 0, so sum_w > 0.
    result = sum / sum_w;
    variance = sum_var / (sum_w * sum_w);
  }
  if (!last) imageStore(variance_out, p, vec4(variance));  // (last: a 1x1 stand-in)
  if (last) {
    vec3 indirect = shows_geometry(tri_p) ? result * albedo_p : src_p.rgb;
    imageStore(out_image, p, vec4(indirect, share));
    vec4 direct = imageLoad(direct_total, p);
    imageStore(out_combined, p, vec4(direct.rgb + indirect, direct.a));
  } else {
    imageStore(out_image, p, vec4(result, share));
  }
}
