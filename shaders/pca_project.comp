#version 460
// pca-project: Z[r][v] = sum_t (X[r][t] - mean[t]) Q[v][t] (bake/pca.h step 3a, first half; also the
// coefficients of step 4 with the eigenvectors as Q). Each invocation computes a register tile of
// SGB_PCA_PROJECT_ROWS rows x SGB_PCA_PROJECT_VECTORS vectors over every column: per vec4 of columns
// it loads one vec4 of each of its rows and vectors and does rows x vectors dot products, so every
// value loaded is used 4 times (the old one-row-per-group kernel used each Q value once). Neighbouring
// invocations share rows and differ in vectors, so their X loads hit the same cache lines. Float64
// products and sums (X converted as loaded), columns in order: deterministic.
#extension GL_GOOGLE_include_directive : require

#include "shared/pca.h"

#define TR SGB_PCA_PROJECT_ROWS
#define TV SGB_PCA_PROJECT_VECTORS

layout(local_size_x = SGB_PCA_GROUP) in;
layout(std430, binding = SGB_PCA_BINDING_X) readonly buffer X { vec4 x[]; };
layout(std430, binding = SGB_PCA_BINDING_MEAN) readonly buffer Mean { dvec4 mean[]; };
layout(std430, binding = SGB_PCA_BINDING_Q) readonly buffer Q { dvec4 q[]; };
layout(std430, binding = SGB_PCA_BINDING_OUT) writeonly buffer Z { double z[]; };
layout(push_constant, std430) uniform Params { PcaParams params; };

void main() {
  uint vector_tiles = params.block / TV;
  uint id = gl_GlobalInvocationID.x;
  uint r0 = (id / vector_tiles) * TR;
  uint v0 = (id % vector_tiles) * TV;
  if (r0 >= params.rows) return;
  uint n = params.columns / 4u;
  // Rows past the batch read its last row (in bounds) and are not written.
  uint row[TR];
  for (uint i = 0u; i < TR; ++i) row[i] = min(r0 + i, params.rows - 1u) * n;
  double sum[TR][TV];
  for (uint i = 0u; i < TR; ++i)
    for (uint j = 0u; j < TV; ++j) sum[i][j] = 0.0;
  for (uint t = 0u; t < n; ++t) {
    dvec4 m = mean[t];
    dvec4 d[TR], w[TV];
    for (uint i = 0u; i < TR; ++i) d[i] = dvec4(x[row[i] + t]) - m;
    for (uint j = 0u; j < TV; ++j) w[j] = q[(v0 + j) * n + t];
    for (uint i = 0u; i < TR; ++i)
      for (uint j = 0u; j < TV; ++j) sum[i][j] += dot(d[i], w[j]);
  }
  for (uint i = 0u; i < TR; ++i)
    if (r0 + i < params.rows)
      for (uint j = 0u; j < TV; ++j) z[(r0 + i) * params.block + v0 + j] = sum[i][j];
}
