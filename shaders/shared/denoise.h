#ifndef SGB_SHARED_DENOISE_H
#define SGB_SHARED_DENOISE_H
// Layout of the indirect light's denoiser (issue 25 item 4; engine/passes/denoise_pass.h):
// "indirect-denoise-<k>" (shaders/indirect_denoise.comp), k = 1 .. iterations: one a-trous
// iteration (Dammertz et al. 2010, as in SVGF: Schied et al. 2017) of a 3x3 B-spline kernel
// ([1/4 1/2 1/4] in each direction: a 5x5 B3 kernel measured no better on the paper scene at
// 2.8x the taps; docs/denoise.md) whose taps lie 2^(k-1) pixels apart, over the indirect light divided by the pixel's base colour
// (demodulated: the filter smooths irradiance, not texture). Edge-stopping weights from the base
// G-buffer: a tap counts when it shows geometry, with weight h(i) h(j) * max(0, n_p . n_q)^power
// * exp(-(|n_p . (x_q - x_p)| / |x_q - x_p| / plane_sigma)^2) (the angle between the pixel's
// tangent plane and the direction to the tap: 0 on one plane, whatever the scale); and, where a
// variance is known, exp(-|l_p - l_q| / (luminance_sigma sqrt(var_p) + 1e-4)) on the demodulated
// luminance, the variance itself filtered with the squared weights (SVGF; with
// SGB_DENOISE_FLAG_LUMINANCE only). The first iteration estimates that variance from the 3x3
// neighbourhood (normal-weighted); the last multiplies the
// base colour back and writes indirect and direct + indirect. Background pixels pass through.
#include "shared/common.h"

#define SGB_DENOISE_GROUP_X 8
#define SGB_DENOISE_GROUP_Y 8

#define SGB_DENOISE_BINDING_SOURCE 0     // rgba32f: the indirect light (first) or the last iteration's, read
#define SGB_DENOISE_BINDING_POSITION 1   // gbuffer-position, read
#define SGB_DENOISE_BINDING_NORMAL 2     // gbuffer-normal, read
#define SGB_DENOISE_BINDING_GEOMETRIC 3  // gbuffer-geometric (w: triangle id), read
#define SGB_DENOISE_BINDING_TRIANGLES 4  // scene triangle texels (material index), read
#define SGB_DENOISE_BINDING_MATERIALS 5  // scene material texels (base colour), read
#define SGB_DENOISE_BINDING_DIRECT 6     // direct radiance (last: added), read
#define SGB_DENOISE_BINDING_OUT 7        // rgba32f: demodulated rgb, or (last) the indirect light; a: the gather's a, written
#define SGB_DENOISE_BINDING_COMBINED 8   // rgba32f: direct + indirect (last only), written
#define SGB_DENOISE_BINDING_VARIANCE_IN 10   // r32f: the variance of the source's luminance (not first), read
#define SGB_DENOISE_BINDING_VARIANCE_OUT 11  // r32f: the variance of the output's luminance, written

#define SGB_DENOISE_FLAG_FIRST 1u      // the source is the gather's (modulated) indirect light
#define SGB_DENOISE_FLAG_LAST 2u       // modulate, write indirect and combined
#define SGB_DENOISE_FLAG_LUMINANCE 4u  // the variance-guided luminance weight

SGB_GPU_BEGIN
struct DenoiseParams {
  uint width;
  uint height;
  uint step;             // the taps' spacing in pixels: 2^(k-1)
  uint flags;            // SGB_DENOISE_FLAG_*
  float normal_power;    // the normal weight's exponent
  float plane_sigma;     // the plane weight's scale (a tangent of the angle)
  float luminance_sigma; // the luminance weight's scale (standard deviations)
  uint pad0;
};
SGB_GPU_END
SGB_CHECK_SIZE(sgb::gpu::DenoiseParams, 32)

#endif
