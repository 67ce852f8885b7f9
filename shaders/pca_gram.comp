#version 460
// pca-gram: G[i][l] = scale sum_t A[i][t] B[l][t] in float64 for i < count_a, l < count_b, into the
// state at out_offset (row-major, count_b per row). Step 3b (H = Q Y^T / rows) and the principal angle
// of step 3d (R R^T). One work group per 4 x 4 tile of G: each invocation sums a strided slice of the
// columns for the 16 products (each loaded value used 4 times), then the group adds the 64 partial
// sums of each product in a fixed order: deterministic. A and B have their rows padded to
// SGB_PCA_CHUNK, so a tile never reads past them.
#extension GL_GOOGLE_include_directive : require

#include "shared/pca.h"

layout(local_size_x = SGB_PCA_GROUP) in;
layout(std430, binding = SGB_PCA_BINDING_A) readonly buffer A { dvec4 a[]; };
layout(std430, binding = SGB_PCA_BINDING_B) readonly buffer B { dvec4 b[]; };
layout(std430, binding = SGB_PCA_BINDING_STATE) buffer State { double state[]; };
layout(push_constant, std430) uniform Params { PcaSmallParams params; };

shared double partial[16][SGB_PCA_GROUP];

void main() {
  uint lid = gl_LocalInvocationIndex;
  uint i0 = gl_WorkGroupID.x * 4u, l0 = gl_WorkGroupID.y * 4u;
  uint n = params.columns / 4u;
  double acc[16];
  for (uint e = 0u; e < 16u; ++e) acc[e] = 0.0;
  for (uint t = lid; t < n; t += SGB_PCA_GROUP) {
    dvec4 u[4], w[4];
    for (uint i = 0u; i < 4u; ++i) u[i] = a[(i0 + i) * n + t];
    for (uint l = 0u; l < 4u; ++l) w[l] = b[(l0 + l) * n + t];
    for (uint i = 0u; i < 4u; ++i)
      for (uint l = 0u; l < 4u; ++l) acc[4u * i + l] += dot(u[i], w[l]);
  }
  for (uint e = 0u; e < 16u; ++e) partial[e][lid] = acc[e];
  barrier();
  if (lid < 16u) {
    uint i = i0 + lid / 4u, l = l0 + lid % 4u;
    double s = 0.0;
    for (uint k = 0u; k < SGB_PCA_GROUP; ++k) s += partial[lid][k];
    if (i < params.count_a && l < params.count_b) state[params.out_offset + i * params.count_b + l] = s * params.scale;
  }
}
