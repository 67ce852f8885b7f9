#version 460
// pca-accumulate: Y[v][t] = sum_r Z[r][v] (X[r][t] - mean[t]) (bake/pca.h step 3a, second half).
// One invocation per column t; neighbouring invocations read neighbouring floats of each row, and
// Z[r][v] is the same for the whole group (a broadcast). Rows in order: deterministic.
#extension GL_GOOGLE_include_directive : require

#include "shared/pca.h"

layout(local_size_x = SGB_PCA_GROUP) in;
layout(std430, binding = SGB_PCA_BINDING_X) readonly buffer X { float x[]; };
layout(std430, binding = SGB_PCA_BINDING_MEAN) readonly buffer Mean { float mean[]; };
layout(std430, binding = SGB_PCA_BINDING_Q) readonly buffer Z { float z[]; };
layout(std430, binding = SGB_PCA_BINDING_OUT) writeonly buffer Y { float y[]; };
layout(push_constant, std430) uniform Params { PcaParams params; };

void main() {
  uint t = gl_GlobalInvocationID.x;
  uint n = params.columns;
  if (t >= n) return;
  float m = mean[t];
  for (uint v0 = 0u; v0 < params.block; v0 += SGB_PCA_CHUNK) {
    float acc[SGB_PCA_CHUNK];
    for (uint c = 0u; c < SGB_PCA_CHUNK; ++c) acc[c] = 0.0;
    for (uint r = 0u; r < params.rows; ++r) {
      float v = x[r * n + t] - m;
      for (uint c = 0u; c < SGB_PCA_CHUNK; ++c)
        if (v0 + c < params.block) acc[c] += z[r * params.block + v0 + c] * v;
    }
    for (uint c = 0u; c < SGB_PCA_CHUNK; ++c)
      if (v0 + c < params.block) y[(v0 + c) * n + t] = acc[c];
  }
}
