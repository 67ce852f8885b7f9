#version 460
// pca-project: Z[r][v] = sum_t (X[r][t] - mean[t]) Q[v][t] (bake/pca.h step 3a, first half). One
// work group per row: each invocation sums a strided slice of the row for SGB_PCA_CHUNK vectors at
// a time, then a shared-memory tree reduction. Fixed order: deterministic.
#extension GL_GOOGLE_include_directive : require

#include "shared/pca.h"

layout(local_size_x = SGB_PCA_GROUP) in;
layout(std430, binding = SGB_PCA_BINDING_X) readonly buffer X { vec4 x[]; };
layout(std430, binding = SGB_PCA_BINDING_MEAN) readonly buffer Mean { vec4 mean[]; };
layout(std430, binding = SGB_PCA_BINDING_Q) readonly buffer Q { vec4 q[]; };
layout(std430, binding = SGB_PCA_BINDING_OUT) writeonly buffer Z { float z[]; };
layout(push_constant, std430) uniform Params { PcaParams params; };

shared float partial[SGB_PCA_CHUNK * SGB_PCA_GROUP];

void main() {
  uint row = gl_WorkGroupID.x;
  uint lid = gl_LocalInvocationIndex;
  uint n = params.columns / 4u;
  for (uint v0 = 0u; v0 < params.block; v0 += SGB_PCA_CHUNK) {
    float acc[SGB_PCA_CHUNK];
    for (uint c = 0u; c < SGB_PCA_CHUNK; ++c) acc[c] = 0.0;
    if (row < params.rows) {
      for (uint t = lid; t < n; t += SGB_PCA_GROUP) {
        vec4 v = x[row * n + t] - mean[t];
        for (uint c = 0u; c < SGB_PCA_CHUNK; ++c) acc[c] += dot(v, q[(v0 + c) * n + t]);
      }
    }
    for (uint c = 0u; c < SGB_PCA_CHUNK; ++c) partial[c * SGB_PCA_GROUP + lid] = acc[c];
    barrier();
    for (uint s = SGB_PCA_GROUP / 2u; s > 0u; s >>= 1u) {
      if (lid < s)
        for (uint c = 0u; c < SGB_PCA_CHUNK; ++c) partial[c * SGB_PCA_GROUP + lid] += partial[c * SGB_PCA_GROUP + lid + s];
      barrier();
    }
    if (row < params.rows && lid < SGB_PCA_CHUNK)
      z[row * params.block + v0 + lid] = partial[lid * SGB_PCA_GROUP];
    barrier();
  }
}
