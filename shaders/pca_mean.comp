#version 460
// pca-mean: the mean pass (bake/pca.h step 1) for one batch: mean_sum[t] += sum_r X[r][t] in float64,
// rows in order (deterministic, and exact for float data up to 2^29 rows of equal magnitude). On the
// last batch, mean = mean_sum / rows.
#extension GL_GOOGLE_include_directive : require

#include "shared/pca.h"

layout(local_size_x = SGB_PCA_GROUP) in;
layout(std430, binding = SGB_PCA_BINDING_X) readonly buffer X { vec4 x[]; };
layout(std430, binding = SGB_PCA_BINDING_MEAN) buffer Sum { dvec4 mean_sum[]; };
layout(std430, binding = SGB_PCA_BINDING_Q) writeonly buffer Mean { dvec4 mean[]; };
layout(push_constant, std430) uniform Params { PcaParams params; };

void main() {
  uint t = gl_GlobalInvocationID.x;
  uint n = params.columns / 4u;
  if (t >= n) return;
  dvec4 s = (params.flags & SGB_PCA_FLAG_FIRST_BATCH) != 0u ? dvec4(0.0) : mean_sum[t];
  for (uint r = 0u; r < params.rows; ++r) s += dvec4(x[r * n + t]);
  mean_sum[t] = s;
  if ((params.flags & SGB_PCA_FLAG_LAST_BATCH) != 0u) mean[t] = s * params.inv_rows;
}
