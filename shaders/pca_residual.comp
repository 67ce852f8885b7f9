#version 460
// pca-residual: for the principal angle of step 3d (subspace_angle() in bake/pca.cpp), work group i
// computes R_i = U_i - sum_p (U'_p . R_i) U'_p over the previous iteration's top-n Ritz vectors U'_p,
// p in order, twice (as in Gram-Schmidt, so that R is accurate when tiny), for i < n, where n is the
// nonzero count of this iteration and of the previous one (the state's, by parity); nothing when
// they differ (the subspaces are not comparable: the host takes the angle as pi/2). Every invocation
// owns the same strided entries of R_i; the dot products are summed in a fixed-order tree. The loops
// stay far below lavapipe's 65,535 iterations per invocation (see pca_orthonormalise.comp): at most
// 2 x 64 dot products of 16,384 / 4 / SGB_PCA_VECTOR_GROUP steps each.
#extension GL_GOOGLE_include_directive : require

#include "shared/pca.h"

#define G SGB_PCA_VECTOR_GROUP

layout(local_size_x = G) in;
layout(std430, binding = SGB_PCA_BINDING_A) readonly buffer U { dvec4 u[]; };
layout(std430, binding = SGB_PCA_BINDING_B) readonly buffer Previous { dvec4 previous[]; };
layout(std430, binding = SGB_PCA_BINDING_C) buffer R { dvec4 r[]; };
layout(std430, binding = SGB_PCA_BINDING_STATE) readonly buffer State { double state[]; };
layout(push_constant, std430) uniform Params { PcaSmallParams params; };

shared double partial[G];

double group_sum(double v) {
  uint lid = gl_LocalInvocationIndex;
  partial[lid] = v;
  barrier();
  for (uint s = G / 2u; s > 0u; s >>= 1u) {
    if (lid < s) partial[lid] += partial[lid + s];
    barrier();
  }
  double total = partial[0];
  barrier();  // everyone has read partial[0] before the next sum writes it
  return total;
}

void main() {
  uint i = gl_WorkGroupID.x, lid = gl_LocalInvocationIndex;
  uint n = uint(state[SGB_PCA_STATE_NONZERO + (params.iteration & 1u)]);
  uint before = uint(state[SGB_PCA_STATE_NONZERO + ((params.iteration + 1u) & 1u)]);
  if (n != before || i >= n) return;
  uint n4 = params.columns / 4u;
  for (uint t = lid; t < n4; t += G) r[i * n4 + t] = u[i * n4 + t];
  for (int pass = 0; pass < 2; ++pass)
    for (uint p = 0u; p < n; ++p) {
      double s = 0.0;
      for (uint t = lid; t < n4; t += G) s += dot(previous[p * n4 + t], r[i * n4 + t]);
      double h = group_sum(s);
      for (uint t = lid; t < n4; t += G) r[i * n4 + t] -= h * previous[p * n4 + t];
    }
}
