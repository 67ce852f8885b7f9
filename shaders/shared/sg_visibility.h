#ifndef SGB_SHARED_SG_VISIBILITY_H
#define SGB_SHARED_SG_VISIBILITY_H
// The visible part of an SG lobe from the baked SSDF (METHOD.md 3.5), one source for the shaders
// (vertex-visibility, sg-direct, the indirect passes) and the host (sg-direct's per-lobe tables).
#include "shared/sg.h"

#ifdef __cplusplus
#include <cmath>
namespace sgb::gpu {
using std::sin;
}  // namespace sgb::gpu
#endif

// SGB_UNOCCLUDED / SGB_OCCLUDED: no boundary (no bake, or a traced shadow ray): 1 or 0.
#define SGB_UNOCCLUDED 1.0e3f
#define SGB_OCCLUDED -1.0e3f

SGB_GPU_BEGIN

// The visible part of a lobe whose axis lies at signed angle `ssdf` from the visibility boundary.
SGB_INLINE float visible_part(float sharpness, float ssdf) {
  if (ssdf >= SGB_UNOCCLUDED) return 1.0f;
  if (ssdf <= SGB_OCCLUDED) return 0.0f;
  float d = clamp(ssdf, -1.5707963f, 1.5707963f);
  // Far from the boundary in units of the lobe's width (the visible part tends to Phi(sqrt(l) d)
  // for sharp lobes): 1 or 0 to within 3e-7, without the integral.
  float z = sqrt(sharpness) * d;
  if (z > 5.0f) return 1.0f;
  if (z < -5.0f) return 0.0f;
  return clamp(sg_hemispherical_integral(sharpness, sin(d)) / sg_integral(sharpness), 0.0f, 1.0f);
}

SGB_GPU_END

#endif
