#version 460
// pca-ritz: the Ritz vectors of step 3c, U[a] = sum_v V[a][v] Q[v] (z = 0) and CU[a] = scale sum_v
// V[a][v] Y[v] (z = 1, scale = 1 / rows), with V the sorted eigenvectors of H from pca-small (rows
// of the state's VS). Each invocation computes 8 output vectors x 4 columns (float64), v in order.
#extension GL_GOOGLE_include_directive : require

#include "shared/pca.h"

#define TA 8u

layout(local_size_x = SGB_PCA_GROUP) in;
layout(std430, binding = SGB_PCA_BINDING_A) readonly buffer Q { dvec4 q[]; };
layout(std430, binding = SGB_PCA_BINDING_B) readonly buffer Y { dvec4 y[]; };
layout(std430, binding = SGB_PCA_BINDING_C) writeonly buffer U { dvec4 u[]; };
layout(std430, binding = SGB_PCA_BINDING_D) writeonly buffer CU { dvec4 cu[]; };
layout(std430, binding = SGB_PCA_BINDING_STATE) readonly buffer State { double state[]; };
layout(push_constant, std430) uniform Params { PcaSmallParams params; };

void main() {
  uint t = gl_GlobalInvocationID.x;
  uint a0 = gl_WorkGroupID.y * TA;
  uint n = params.columns / 4u;
  if (t >= n) return;
  uint b = params.block;
  bool images = gl_WorkGroupID.z == 1u;
  dvec4 acc[TA];
  for (uint a = 0u; a < TA; ++a) acc[a] = dvec4(0.0);
  for (uint v = 0u; v < b; ++v) {
    dvec4 w = images ? y[v * n + t] : q[v * n + t];
    for (uint a = 0u; a < TA; ++a) acc[a] += state[SGB_PCA_STATE_VS + min(a0 + a, b - 1u) * b + v] * w;
  }
  for (uint a = 0u; a < TA; ++a) {
    if (a0 + a >= b) break;
    if (images)
      cu[(a0 + a) * n + t] = acc[a] * params.scale;
    else
      u[(a0 + a) * n + t] = acc[a];
  }
}
