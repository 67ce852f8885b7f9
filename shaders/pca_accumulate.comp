#version 460
// pca-accumulate: Y[v][t] = sum_r Z[r][v] (X[r][t] - mean[t]) (bake/pca.h step 3a, second half).
// One invocation per 4 columns (a vec4); neighbouring invocations read neighbouring vec4s of each
// row, and Z[r][v] is the same for the whole group (a broadcast). Rows in order: deterministic.
#extension GL_GOOGLE_include_directive : require

#include "shared/pca.h"

layout(local_size_x = SGB_PCA_GROUP) in;
layout(std430, binding = SGB_PCA_BINDING_X) readonly buffer X { vec4 x[]; };
layout(std430, binding = SGB_PCA_BINDING_MEAN) readonly buffer Mean { vec4 mean[]; };
layout(std430, binding = SGB_PCA_BINDING_Q) readonly buffer Z { float z[]; };
layout(std430, binding = SGB_PCA_BINDING_OUT) writeonly buffer Y { vec4 y[]; };
layout(push_constant, std430) uniform Params { PcaParams params; };

void main() {
  uint t = gl_GlobalInvocationID.x;
  uint n = params.columns / 4u;
  if (t >= n) return;
  vec4 m = mean[t];
  for (uint v0 = 0u; v0 < params.block; v0 += SGB_PCA_CHUNK) {
    vec4 acc[SGB_PCA_CHUNK];
    for (uint c = 0u; c < SGB_PCA_CHUNK; ++c) acc[c] = vec4(0.0);
    for (uint r = 0u; r < params.rows; ++r) {
      vec4 v = x[r * n + t] - m;
      for (uint c = 0u; c < SGB_PCA_CHUNK; ++c) acc[c] += z[r * params.block + v0 + c] * v;
    }
    for (uint c = 0u; c < SGB_PCA_CHUNK; ++c) y[(v0 + c) * n + t] = acc[c];
  }
}
