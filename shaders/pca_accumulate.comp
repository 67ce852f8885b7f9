#version 460
// pca-accumulate: Y[v][t] += sum_r Z[r][v] (X[r][t] - mean[t]) (bake/pca.h step 3a, second half),
// Y in float64 across batches. Each invocation computes a register tile of SGB_PCA_ACCUMULATE_VECTORS
// vectors x 4 columns: per row one vec4 of X and the tile's Z values (vec4 loads), so every X value is
// used SGB_PCA_ACCUMULATE_VECTORS times. Neighbouring invocations take neighbouring columns and share
// the Z row (the same cache line). Float64 products and sums (X converted as loaded); rows in order:
// deterministic. With SGB_PCA_FLAG_VARIANCE the first vector tile also sums (X - mean)^2 per
// column (the total variance of the first pass).
#extension GL_GOOGLE_include_directive : require

#include "shared/pca.h"

#define TV SGB_PCA_ACCUMULATE_VECTORS
#define TC SGB_PCA_ACCUMULATE_COLUMNS4

layout(local_size_x = SGB_PCA_GROUP) in;
layout(std430, binding = SGB_PCA_BINDING_X) readonly buffer X { vec4 x[]; };
layout(std430, binding = SGB_PCA_BINDING_MEAN) readonly buffer Mean { dvec4 mean[]; };
layout(std430, binding = SGB_PCA_BINDING_Q) readonly buffer Z { dvec4 z[]; };
layout(std430, binding = SGB_PCA_BINDING_OUT) buffer Y { dvec4 y[]; };
layout(std430, binding = SGB_PCA_BINDING_VARIANCE) buffer Variance { dvec4 variance[]; };
layout(push_constant, std430) uniform Params { PcaParams params; };

void main() {
  uint n = params.columns / 4u;
  uint t0 = gl_GlobalInvocationID.x * TC;
  uint v0 = gl_WorkGroupID.y * TV;
  if (t0 >= n) return;
  uint zn = params.block / 4u;  // Z row length in vec4s
  bool squares = (params.flags & SGB_PCA_FLAG_VARIANCE) != 0u && v0 == 0u;
  // Columns past the last read the last vec4 (in bounds) and are not written.
  uint tc[TC];
  dvec4 m[TC];
  for (uint c = 0u; c < TC; ++c) {
    tc[c] = min(t0 + c, n - 1u);
    m[c] = mean[tc[c]];
  }
  dvec4 sum[TV][TC];
  dvec4 square_sum[TC];
  for (uint c = 0u; c < TC; ++c) {
    for (uint j = 0u; j < TV; ++j) sum[j][c] = dvec4(0.0);
    square_sum[c] = dvec4(0.0);
  }
  for (uint r = 0u; r < params.rows; ++r) {
    dvec4 d[TC];
    for (uint c = 0u; c < TC; ++c) d[c] = dvec4(x[r * n + tc[c]]) - m[c];
    for (uint j4 = 0u; j4 < TV / 4u; ++j4) {
      dvec4 w = z[r * zn + v0 / 4u + j4];
      for (uint c = 0u; c < TC; ++c) {
        sum[4u * j4 + 0u][c] += w.x * d[c];
        sum[4u * j4 + 1u][c] += w.y * d[c];
        sum[4u * j4 + 2u][c] += w.z * d[c];
        sum[4u * j4 + 3u][c] += w.w * d[c];
      }
    }
    if (squares)
      for (uint c = 0u; c < TC; ++c) square_sum[c] += d[c] * d[c];
  }
  bool first = (params.flags & SGB_PCA_FLAG_FIRST_BATCH) != 0u;
  for (uint c = 0u; c < TC; ++c) {
    uint t = t0 + c;
    if (t >= n) break;
    for (uint j = 0u; j < TV; ++j) {
      uint i = (v0 + j) * n + t;
      y[i] = first ? sum[j][c] : y[i] + sum[j][c];
    }
    if (squares) variance[t] = first ? square_sum[c] : variance[t] + square_sum[c];
  }
}
