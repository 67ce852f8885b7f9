// The body of the bake-visibility kernels (shaders/bake_visibility.comp, bake_visibility_small.comp):
// the including file sets SGB_BAKE_VISIBILITY_QUERIES (texels per invocation) before including it.
#ifndef SGB_LIB_BAKE_VISIBILITY_GLSL
#define SGB_LIB_BAKE_VISIBILITY_GLSL

#include "shared/bake_visibility.h"

layout(local_size_x = SGB_BAKE_VISIBILITY_GROUP) in;
layout(std430, binding = SGB_BAKE_VISIBILITY_BINDING_MAPS) readonly buffer Maps { float maps[]; };
layout(std430, binding = SGB_BAKE_VISIBILITY_BINDING_SSDF) writeonly buffer Ssdf { float ssdf[]; };
layout(push_constant, std430) uniform Params { BakeVisibilityParams params; };

shared uint mask_bits[SGB_BAKE_VISIBILITY_MAX_TEXELS / 32];
// The texels sorted by class: visible ones from the front, occluded ones from the back.
shared uint sorted_texels[SGB_BAKE_VISIBILITY_MAX_TEXELS];
shared uint class_count[2];  // visible, occluded texels
// One chunk of boundary directions: the visible class's from the front, the occluded's from the back.
shared float chunk_x[SGB_BAKE_VISIBILITY_CHUNK];
shared float chunk_y[SGB_BAKE_VISIBILITY_CHUNK];
shared float chunk_z[SGB_BAKE_VISIBILITY_CHUNK];
shared uint chunk_count[2];

bool visible_at(uint t) { return (mask_bits[t >> 5u] & (1u << (t & 31u))) != 0u; }

// The host's texel centre (BoundarySsdf, ssdf_from_map): ((i + 0.5) / R_v, (j + 0.5) / R_v).
vec3 texel_direction(uint t, uint rv) {
  float r = float(rv);
  return sgb_hemisphere_direction(vec2((float(t % rv) + 0.5f) / r, (float(t / rv) + 0.5f) / r));
}

void main() {
  uint row = gl_WorkGroupID.x;
  uint lid = gl_LocalInvocationIndex;
  uint rv = params.resolution;
  uint r = params.map_resolution;
  uint texels = rv * rv;
  uint f = r / rv;

  // 1. The mask: a coarse texel is visible when at least half of its f x f fine texels are.
  for (uint w = lid; w < (texels + 31u) / 32u; w += SGB_BAKE_VISIBILITY_GROUP) mask_bits[w] = 0u;
  if (lid == 0u) {
    class_count[0] = 0u;
    class_count[1] = 0u;
  }
  barrier();
  uint base = row * r * r;
  for (uint t = lid; t < texels; t += SGB_BAKE_VISIBILITY_GROUP) {
    uint first = base + (t / rv) * f * r + (t % rv) * f;
    uint visible = 0u;
    for (uint y = 0u; y < f; ++y)
      for (uint x = 0u; x < f; ++x) visible += maps[first + y * r + x] == 0.0f ? 1u : 0u;
    if (2u * visible >= f * f) {
      atomicOr(mask_bits[t >> 5u], 1u << (t & 31u));
      sorted_texels[atomicAdd(class_count[0], 1u)] = t;
    } else {
      sorted_texels[texels - 1u - atomicAdd(class_count[1], 1u)] = t;
    }
  }
  barrier();
  uint visible_texels = class_count[0];
  uint out_base = row * texels;
  if (visible_texels == 0u || visible_texels == texels) {  // one class: +-pi everywhere (uniform)
    float v = visible_texels == 0u ? -3.14159265f : 3.14159265f;
    for (uint t = lid; t < texels; t += SGB_BAKE_VISIBILITY_GROUP) ssdf[out_base + t] = v;
    return;
  }

  // 2. This invocation's queries: slot s < visible_texels is a visible texel.
  uint queries = (texels + SGB_BAKE_VISIBILITY_GROUP - 1u) / SGB_BAKE_VISIBILITY_GROUP;
  vec3 q[SGB_BAKE_VISIBILITY_QUERIES];
  float best[SGB_BAKE_VISIBILITY_QUERIES];
  // Every loop over k is unrolled, so q and best stay in registers (one dynamic index would put
  // them in memory).
  [[unroll]] for (uint k = 0u; k < SGB_BAKE_VISIBILITY_QUERIES; ++k) {
    uint s = lid + k * SGB_BAKE_VISIBILITY_GROUP;
    q[k] = s < texels ? texel_direction(sorted_texels[s], rv) : vec3(0.0f);
    best[k] = -1.0f;  // the host's start value
  }

  // 3. Chunks of the map in texel order: their boundary texels into shared memory, then every
  // query sweeps the other class's entries.
  for (uint c0 = 0u; c0 < texels; c0 += SGB_BAKE_VISIBILITY_CHUNK) {
    barrier();  // the previous chunk's sweeps are done
    if (lid == 0u) {
      chunk_count[0] = 0u;
      chunk_count[1] = 0u;
    }
    barrier();
    uint c1 = min(c0 + SGB_BAKE_VISIBILITY_CHUNK, texels);
    for (uint t = c0 + lid; t < c1; t += SGB_BAKE_VISIBILITY_GROUP) {
      bool v = visible_at(t);
      int i = int(t % rv), j = int(t / rv);
      bool edge = false;
      for (int nj = max(j - 1, 0); nj <= min(j + 1, int(rv) - 1); ++nj)
        for (int ni = max(i - 1, 0); ni <= min(i + 1, int(rv) - 1); ++ni)
          edge = edge || visible_at(uint(nj) * rv + uint(ni)) != v;
      if (edge) {
        vec3 d = texel_direction(t, rv);
        uint e = v ? atomicAdd(chunk_count[0], 1u) : SGB_BAKE_VISIBILITY_CHUNK - 1u - atomicAdd(chunk_count[1], 1u);
        chunk_x[e] = d.x;
        chunk_y[e] = d.y;
        chunk_z[e] = d.z;
      }
    }
    barrier();
    // Entry by entry, each against all of this invocation's queries of the other class (in
    // registers): lavapipe loads shared memory lane by lane, so a loaded entry serves up to 16
    // queries. Slot s = lid + k * GROUP is visible for s < visible_texels: for every invocation,
    // k below visible_texels / GROUP are visible and k from ceil(visible_texels / GROUP) occluded.
    uint visible_entries = chunk_count[0], occluded_entries = chunk_count[1];
    uint k_visible_end = (visible_texels + SGB_BAKE_VISIBILITY_GROUP - 1u) / SGB_BAKE_VISIBILITY_GROUP;
    uint k_occluded_begin = visible_texels / SGB_BAKE_VISIBILITY_GROUP;
    for (uint e = SGB_BAKE_VISIBILITY_CHUNK - occluded_entries; e < SGB_BAKE_VISIBILITY_CHUNK; ++e) {
      vec3 b = vec3(chunk_x[e], chunk_y[e], chunk_z[e]);
      [[unroll]] for (uint k = 0u; k < SGB_BAKE_VISIBILITY_QUERIES; ++k) {
        if (k < k_visible_end) {
          // precise: no FMA, so the dot product rounds as the host's a*b + c*d + e*f.
          precise float d = q[k].x * b.x + q[k].y * b.y + q[k].z * b.z;
          best[k] = lid + k * SGB_BAKE_VISIBILITY_GROUP < visible_texels ? max(best[k], d) : best[k];
        }
      }
    }
    for (uint e = 0u; e < visible_entries; ++e) {
      vec3 b = vec3(chunk_x[e], chunk_y[e], chunk_z[e]);
      [[unroll]] for (uint k = 0u; k < SGB_BAKE_VISIBILITY_QUERIES; ++k) {
        if (k >= k_occluded_begin && k < queries) {
          precise float d = q[k].x * b.x + q[k].y * b.y + q[k].z * b.z;
          uint s = lid + k * SGB_BAKE_VISIBILITY_GROUP;
          best[k] = s >= visible_texels && s < texels ? max(best[k], d) : best[k];
        }
      }
    }
  }

  // 4. The angle, as the host: sgb_ssdf_angle of the largest dot product minus half a spacing.
  [[unroll]] for (uint k = 0u; k < SGB_BAKE_VISIBILITY_QUERIES; ++k) {
    uint s = lid + k * SGB_BAKE_VISIBILITY_GROUP;
    if (s >= texels) break;
    float a = max(0.0f, sgb_ssdf_angle(best[k]) - params.half_texel_spacing);
    ssdf[out_base + sorted_texels[s]] = s < visible_texels ? a : -a;
  }
}

#endif
