#ifndef SGB_SHARED_SG_H
#define SGB_SHARED_SG_H
// The spherical-Gaussian toolkit (METHOD.md section 4), one source for C++ (namespace sgb::gpu,
// glm) and GLSL (compute shaders, through GL_GOOGLE_include_directive). float32 throughout.
//
//   G(v) = amplitude * exp(sharpness * (dot(v, axis) - 1)),   |axis| = 1.
//
// Conventions
// - Every function clamps each sharpness it is given into [SG_MIN_SHARPNESS, SG_MAX_SHARPNESS]
//   (zero, denormal and negative sharpness become SG_MIN_SHARPNESS). sg_product returns the
//   product's sharpness clamped from below only: it is at most l1 + l2 <= 2 SG_MAX_SHARPNESS,
//   and whatever consumes it clamps it again.
// - Axes and normals are meant to be unit vectors; the functions use them as given (a unit axis
//   is never renormalised, so the host and the device see the same bits). Axes longer than 2 are
//   normalised first (sg_guard_axis), so that any finite input gives a finite result; a zero or
//   denormal axis gives a finite but meaningless lobe. Nothing here returns NaN or Inf for
//   finite inputs (tests/unit/sg_test.cpp, tests/gpu/sg_gpu_test.cpp check it).
// - GLSL has no expm1 or log1p: sg_expm1 and sg_log1p below are used in both languages, so that
//   C++ and GLSL compute the same thing. No built-in trigonometry where accuracy matters (Vulkan
//   allows sin/cos an absolute error of 2^-11): the sampling azimuth uses the polynomials of
//   hemisphere.h on a range reduced exactly in turns.
// - Exact functions (eval, integral, product, inner products, vMF pdf and sampling): relative
//   error 1e-5 against the same formula in double (with the float inputs taken as exact) where
//   the value is above 1e-30 (measured: up to 8.8e-6, host and lavapipe). Their exponents are
//   computed in float, so the relative error of a value e^-x grows like x times a few float
//   roundings: it is near 1e-30 (x = 69) that they come close to 1e-5. A GPU's exp may add
//   3 + 2|x| ULP (Vulkan's bound).
//
// The two approximations (no elementary closed form exists), fitted here by minimax against
// adaptive quadrature in double over sharpness 1e-3..1e5 and every cos_theta, both built so that
// the symmetries of the exact integrals hold exactly:
//
// sg_hemispherical_integral(l, c): the integral of the unit lobe over {v : dot(v, n) >= 0},
//   c = dot(axis, n). A sigmoid blend between the exact values at c = +-1, in the manner of
//   Tokuyoshi (2022, "Accurate diffuse lighting from spherical Gaussian lights"); the sigmoid and
//   its fit are ours:
//     H = 2 pi / l * (1 - e^-l) * (e^-l + (1 - e^-l) s(l, c)),
//   exact at c = 1 (2 pi (1 - e^-l) / l) and c = -1 (2 pi (e^-l - e^-2l) / l) for every l, and
//   H(c) + H(-c) = sg_integral(l) exactly (so exactly half at c = 0), since s(-c) = 1 - s(c):
//     s = 1/2 + tanh(q(c)) / (2 tanh(q(1))),   q(c) = a(l) c + b(l) c^3.
//   For large l, s -> Phi(sqrt(l) c), the Gaussian CDF, which 1/2 + tanh(0.7988 x + 0.03528 x^3)/2
//   matches to 1.4e-4 (Bowling et al. 2009's logistic form, refitted minimax); for l -> 0,
//   s -> (1 + c) / 2, which gives the exact first order 2 pi + l (pi c - 2 pi). a(l) and b(l) are
//   rational in l (and sqrt(l)) with those limits; tanh is taken through e^{-2q}, which keeps
//   the relative accuracy far below the horizon. Cost: 4 or 5 exp, 2 sqrt.
//   Measured maximum error (tests/unit/sg_test.cpp, l = 1e-6..1e6, 32 per decade where it peaks,
//   every c): 1.46e-3 absolute, as a fraction of the lobe's full integral sg_integral(l), at
//   l = 3.2, c = 0.74 (SG_HEMI_MAX_ERROR = 1.5e-3 is asserted); below 2e-4 for l > 1000 and
//   1e-5 for l < 0.05. Limitation: an absolute bound. The tail below the horizon decays like
//   e^{-2q}, not like the Gaussian, so far below the horizon the relative error is large though
//   the absolute error is tiny (and the value is exact again at c = -1).
//
// sg_clamped_cosine_accurate(axis, l, n): the integral of G(v) max(dot(v, n), 0), c = dot(axis, n).
//   With C1 and C_1 the exact values at c = 1 and c = -1 and M1 = C1 - C_1 = the integral of
//   G(v) dot(v, axis) over the sphere (the exact identity C(c) - C(-c) = c M1):
//     C = C_1 + M1 * (c s'(l, c) + r(l, c)),   r = m(l) (e^{-g c^2} - e^{-g}) / (2 g),
//   s' a sigmoid of the same form as above (its own a, b), r even and zero at c = +-1, so C is
//   exact at c = +-1 and C(c) - C(-c) = c M1 exactly. For large l this is the Gaussian limit
//   C / sg_integral -> c Phi(z) + phi(z) / sqrt(l), z = sqrt(l) c (g -> l/2, m -> sqrt(l / 2 pi));
//   for l -> 0 it is pi + l (2 pi c / 3 - pi). Below the horizon it falls to C_1 (e^-2l order)
//   at c = -1 instead of leaking like the single-SG cosine. Cost: 6 or 7 exp, 3 sqrt.
//   Measured maximum error: 1.47e-3 absolute, as a fraction of sg_integral(l), at l = 1.9,
//   c = 0.63 (SG_COSINE_MAX_ERROR = 1.5e-3 is asserted); below 1.5e-4 for l > 150. Limitation:
//   below the horizon the odd and even parts cancel and the result is clamped at 0, so where the
//   exact value is below about 1e-3 of sg_integral(l) the relative error is large and the result
//   may be 0 (an underestimate: it never leaks).
#include "shared/common.h"
#include "shared/hemisphere.h"  // sgb_vertex_frame, sgb_sin_quarter, sgb_cos_quarter, clamp

#define SG_MIN_SHARPNESS 1e-6
#define SG_MAX_SHARPNESS 1e7
// Measured maximum absolute errors of the two approximations, as fractions of sg_integral(l):
// the unit tests assert them.
#define SG_HEMI_MAX_ERROR 1.5e-3
#define SG_COSINE_MAX_ERROR 1.5e-3

#ifdef __cplusplus
#include <cmath>
namespace sgb::gpu {
// GLSL's built-ins for floats (hemisphere.h brings abs, sqrt, min and clamp).
using std::exp;
using std::floor;
using std::log;
using std::max;
}  // namespace sgb::gpu
#endif

SGB_GPU_BEGIN

// The product of two unit-amplitude lobes: exp(log_amplitude) * exp(sharpness (dot(v, axis) - 1)).
// Not a buffer layout.
struct SgProduct {
  vec3 axis;
  float sharpness;
  float log_amplitude;
};

SGB_INLINE float sg_clamp_sharpness(float l) { return clamp(l, float(SG_MIN_SHARPNESS), float(SG_MAX_SHARPNESS)); }

// e^x - 1 without cancellation near 0: Taylor to x^7 for |x| < 0.25 (truncation 1.5e-9 relative),
// exp(x) - 1 elsewhere (at |x| >= 0.25 the result is at least 0.22 in magnitude: no cancellation
// beyond a factor 4.5). Finite for x <= 88.
SGB_INLINE float sg_expm1(float x) {
  if (abs(x) < 0.25f)
    return x * (1.0f + x * (0.5f + x * (1.0f / 6.0f + x * (1.0f / 24.0f + x * (1.0f / 120.0f + x * (1.0f / 720.0f + x * (1.0f / 5040.0f)))))));
  return exp(x) - 1.0f;
}

// log(1 + x) for x > -1 without cancellation near 0: 2 atanh(t), t = x / (2 + x), to t^15 for
// |x| < 0.5 (|t| <= 1/3: truncation 1.4e-9 relative; this also avoids GLSL's log on [0.5, 2],
// where Vulkan only bounds its absolute error, 2^-21). x <= -1 is taken as 1 + x = 1e-37.
SGB_INLINE float sg_log1p(float x) {
  if (abs(x) < 0.5f) {
    float t = x / (2.0f + x);
    float t2 = t * t;
    return 2.0f * t *
           (1.0f + t2 * (1.0f / 3.0f + t2 * (1.0f / 5.0f + t2 * (1.0f / 7.0f + t2 * (1.0f / 9.0f + t2 * (1.0f / 11.0f + t2 * (1.0f / 13.0f + t2 * (1.0f / 15.0f))))))));
  }
  return log(max(1.0f + x, 1e-37f));
}

// (e^x - 1 - x) / x^2, for the clamped-cosine integrals at small sharpness: Taylor to x^8 for
// |x| < 0.5 (truncation 1e-9 relative), the direct form elsewhere (cancellation at most 5x).
SGB_INLINE float sg_exp_second_remainder(float x) {
  if (abs(x) < 0.5f)
    return 0.5f + x * (1.0f / 6.0f + x * (1.0f / 24.0f + x * (1.0f / 120.0f + x * (1.0f / 720.0f + x * (1.0f / 5040.0f + x * (1.0f / 40320.0f + x * (1.0f / 362880.0f + x * (1.0f / 3628800.0f))))))));
  return (sg_expm1(x) - x) / (x * x);
}

// v / |v|, or `fallback` when |v| is zero or denormal. Scaled by a power of ten first, so that
// dot(v, v) neither overflows nor underflows for any finite v.
SGB_INLINE vec3 sg_safe_normalize(vec3 v, vec3 fallback) {
  float m = max(max(abs(v.x), abs(v.y)), abs(v.z));
  if (!(m >= 1.17549435e-38f)) return fallback;
  float k = m > 1e18f ? 1e-20f : (m < 1e-18f ? 1e20f : 1.0f);
  vec3 u = v * k;
  return u / sqrt(dot(u, u));
}

// Unit axes (and shorter ones) pass bit for bit; longer ones, where products with a sharpness
// could overflow, are normalised.
SGB_INLINE vec3 sg_guard_axis(vec3 p) { return dot(p, p) <= 4.0f ? p : sg_safe_normalize(p, vec3(0.0f, 0.0f, 1.0f)); }

// G(v) in the near-axis form mu exp(-l |v - p|^2 / 2), equal to mu exp(l (v.p - 1)) for unit v
// and p, without the rounding of v.p near 1 (METHOD.md 4).
SGB_INLINE float sg_eval(vec3 v, vec3 axis, float sharpness, float amplitude) {
  vec3 d = v - axis;
  float x = -0.5f * sg_clamp_sharpness(sharpness) * dot(d, d);
  return x < -104.0f ? 0.0f : amplitude * exp(x);  // e^-104 is below the smallest denormal
}

// The integral of the unit lobe over the sphere, 2 pi (1 - e^-2l) / l.
SGB_INLINE float sg_integral(float sharpness) {
  float l = sg_clamp_sharpness(sharpness);
  return 6.28318531f * -sg_expm1(-2.0f * l) / l;
}

// lambda' = |l1 p1 + l2 p2|, p' = (l1 p1 + l2 p2) / lambda', and the cancellation-free
// log mu' = -l1 l2 |p1 - p2|^2 / (lambda' + l1 + l2) (METHOD.md 4), equal to lambda' - l1 - l2
// for unit axes and valid at every angle: for opposite axes with equal sharpness it gives
// -2 l while lambda' -> 0 (clamped to SG_MIN_SHARPNESS, axis p1).
SGB_INLINE SgProduct sg_product(vec3 p1, float l1, vec3 p2, float l2) {
  p1 = sg_guard_axis(p1);
  p2 = sg_guard_axis(p2);
  l1 = sg_clamp_sharpness(l1);
  l2 = sg_clamp_sharpness(l2);
  vec3 s = l1 * p1 + l2 * p2;
  float s2 = dot(s, s);
  float len = sqrt(s2);
  vec3 d = p1 - p2;
  SgProduct r;
  r.axis = s2 > 1e-36f ? s / len : p1;  // below |s| = 1e-18, dot(s, s) would be denormal
  r.sharpness = max(len, float(SG_MIN_SHARPNESS));
  r.log_amplitude = -(l1 * l2) * dot(d, d) / (len + l1 + l2);
  return r;
}

// The integral over the sphere of G1 G2 (unit amplitudes): 2 pi mu' (1 - e^{-2 lambda'}) / lambda'
// with the product's lambda' and mu'; no sinh, so nothing overflows (METHOD.md 4).
// sg_product_integral takes a product already formed (for callers that also need its axis).
SGB_INLINE float sg_product_integral(SgProduct q) {
  return 6.28318531f * exp(q.log_amplitude) * (-sg_expm1(-2.0f * q.sharpness) / q.sharpness);
}
SGB_INLINE float sg_inner_product(vec3 p1, float l1, vec3 p2, float l2) {
  return sg_product_integral(sg_product(p1, l1, p2, l2));
}

// Its logarithm, for chains of products that underflow.
SGB_INLINE float sg_log_inner_product(vec3 p1, float l1, vec3 p2, float l2) {
  SgProduct q = sg_product(p1, l1, p2, l2);
  return 1.83787707f + q.log_amplitude + log(-sg_expm1(-2.0f * q.sharpness) / q.sharpness);
}

// The normalised sigmoid s(-x) = 1/2 - tanh(q(x)) / (2 tanh(q(1))) for x = |c| in [0, 1], written
// as e^{-2q} (1 - e^{-2 (q(1) - q(x))}) / ((1 + e^{-2q}) (1 - e^{-2 q(1)})) so that it keeps its
// relative accuracy far below the horizon and as l -> 0 (q -> 0).
SGB_INLINE float sg_lower_sigmoid(float a, float b, float x) {
  float q = x * (a + b * x * x);
  float u = 1.0f - x;
  float gap = u * (a + b * (1.0f + x + x * x));  // q(1) - q(x), without cancellation near x = 1
  float e = exp(-2.0f * q);
  return e * sg_expm1(-2.0f * gap) / ((1.0f + e) * sg_expm1(-2.0f * (a + b)));
}

SGB_INLINE float sg_hemispherical_integral(float sharpness, float cos_theta) {
  float l = sg_clamp_sharpness(sharpness);
  float c = clamp(cos_theta, -1.0f, 1.0f);
  // a = 0.7988 l (l + p1) / ((l + p2) sqrt(l + p3)), b = 0.03528 l^3 (l + p4) / (l + p5)^2.5.
  float a = 0.79880144f * l * (l + 5.79009004f) / ((l + 4.04273863f) * sqrt(l + 3.85957387f));
  float b5 = l + 1.89808544f;
  float b = 0.03528205f * (l * l * l) * (l + 9.6358942f) / (b5 * b5 * sqrt(b5));
  float lower = sg_lower_sigmoid(a, b, abs(c));
  float s = c >= 0.0f ? 1.0f - lower : lower;
  float one_minus_e = -sg_expm1(-l);
  return 6.28318531f * (one_minus_e / l) * (exp(-l) + one_minus_e * s);
}

// The clamped cosine as one SG, lambda 2.133 and mu 1.17 (Wang et al. 2009): mu times the inner
// product. Leaks light from below the horizon for sharp lobes (METHOD.md 4): the paper's mode.
SGB_INLINE float sg_clamped_cosine_paper(vec3 axis, float sharpness, vec3 n) {
  return 1.17f * sg_inner_product(axis, sharpness, n, 2.133f);
}

// The parts of sg_clamped_cosine_accurate that depend on the sharpness alone, for a lobe whose
// integral many normals need (the direct pass computes them once per lobe on the host):
// c0 = (C_1, M1, a, b), c1 = (g, m, expm1(-2 (a + b)), 0).
struct SgCosineConstants {
  vec4 c0;
  vec4 c1;
};
SGB_INLINE SgCosineConstants sg_clamped_cosine_constants(float sharpness) {
  float l = sg_clamp_sharpness(sharpness);
  float e = exp(-l);
  // C_1 = 2 pi e^-l (1 - e^-l (1 + l)) / l^2 = 2 pi e^-2l (e^l - 1 - l) / l^2.
  float lower = l < 0.5f ? 6.28318531f * (e * e) * sg_exp_second_remainder(l) : 6.28318531f * e * (1.0f - e * (1.0f + l)) / (l * l);
  // M1 = 4 pi e^-l (l cosh l - sinh l) / l^2 = 2 pi ((1 + e^-2l) / l - (1 - e^-2l) / l^2).
  float moment;
  if (l < 1.0f) {
    float l2 = l * l;  // (l cosh l - sinh l) / l^2 = l/3 + l^3/30 + l^5/840 + l^7/45360 + l^9/3991680
    moment = 12.5663706f * e * l * (1.0f / 3.0f + l2 * (1.0f / 30.0f + l2 * (1.0f / 840.0f + l2 * (1.0f / 45360.0f + l2 * (1.0f / 3991680.0f)))));
  } else {
    float e2 = e * e;
    moment = 6.28318531f * ((1.0f + e2) - (1.0f - e2) / l) / l;
  }
  float a = 0.79880144f * l * (l + 6.33022437f) / ((l + 4.5483254f) * sqrt(l + 3.82652392f));
  float b5 = l + 2.25147972f;
  float b = 0.03528205f * (l * l * l) * (l + 3.94906288f) / (b5 * b5 * sqrt(b5));
  float g = 0.5f * (l * l * l) / (l * l + 5.56384389f);
  float mp = 1.0f + 0.349587209f * l;
  float m = sqrt(l * 0.159154943f + 1.0f / (mp * mp));
  SgCosineConstants k;
  k.c0 = vec4(lower, moment, a, b);
  k.c1 = vec4(g, m, sg_expm1(-2.0f * (a + b)), 0.0f);
  return k;
}
// sg_clamped_cosine_accurate from its constants and c = dot(axis, n).
SGB_INLINE float sg_clamped_cosine_accurate_at(SgCosineConstants k, float cos_theta) {
  float c = clamp(cos_theta, -1.0f, 1.0f);
  float a = k.c0.z, b = k.c0.w, g = k.c1.x;
  float x = abs(c);
  // sg_lower_sigmoid(a, b, x) with its x-independent denominator taken from the constants.
  float q = x * (a + b * x * x);
  float gap = (1.0f - x) * (a + b * (1.0f + x + x * x));
  float e = exp(-2.0f * q);
  float sl = e * sg_expm1(-2.0f * gap) / ((1.0f + e) * k.c1.z);
  float odd = c >= 0.0f ? c * (1.0f - sl) : c * sl;
  // r = m (e^{-g c^2} - e^{-g}) / (2 g) = -m e^{-g c^2} expm1(-g (1 - c^2)) / (2 g).
  float even = -k.c1.y * exp(-g * x * x) * sg_expm1(-g * ((1.0f - x) * (1.0f + x))) / (2.0f * g);
  return max(k.c0.x + k.c0.y * (odd + even), 0.0f);
}
SGB_INLINE float sg_clamped_cosine_accurate(vec3 axis, float sharpness, vec3 n) {
  axis = sg_guard_axis(axis);
  n = sg_guard_axis(n);
  return sg_clamped_cosine_accurate_at(sg_clamped_cosine_constants(sharpness), dot(axis, n));
}

// The vMF distribution of the lobe: 1 - cos(theta) = -log1p(xi (e^-2l - 1)) / l (the inverse
// CDF, METHOD.md 4), in [0, 2]. Where z = 1 + xi (e^-2l - 1) < 1/2 it is formed as
// (1 - xi) + xi e^-2l (1 - xi is exact there, xi > 1/2), without cancellation; z >= 2^-24
// unless xi = 1.
SGB_INLINE float sg_vmf_one_minus_cos(float sharpness, float xi) {
  float l = sg_clamp_sharpness(sharpness);
  xi = clamp(xi, 0.0f, 1.0f);
  float y = xi * sg_expm1(-2.0f * l);
  float z = (1.0f - xi) + xi * exp(-2.0f * l);  // below 1e-37 only at xi = 1, where log z = -2l
  float lg = y > -0.5f ? sg_log1p(y) : (z > 1e-37f ? log(z) : -2.0f * l);
  return clamp(-lg / l, 0.0f, 2.0f);
}

// cos(theta) and sin(theta) of a vMF sample. On the far half (1 - cos > 1, only reached for
// l < 40) the distance from the antipode, 1 + cos = log1p((1 - xi) (e^2l - 1)) / l, is computed
// directly, so that sin = sqrt((1 + cos)(1 - cos)) keeps its relative accuracy there too.
SGB_INLINE vec2 sg_vmf_cos_sin(float sharpness, float xi) {
  float l = sg_clamp_sharpness(sharpness);
  float w = sg_vmf_one_minus_cos(l, xi);
  if (w > 1.0f && l < 40.0f) {
    float w_far = clamp(sg_log1p((1.0f - clamp(xi, 0.0f, 1.0f)) * sg_expm1(2.0f * l)) / l, 0.0f, 2.0f);
    return vec2(w_far - 1.0f, sqrt(max(w_far * (2.0f - w_far), 0.0f)));
  }
  return vec2(1.0f - w, sqrt(max(w * (2.0f - w), 0.0f)));  // sin^2 = (1 - cos)(1 + cos), no cancellation
}

// cos and sin of 2 pi t: reduced exactly to a quarter turn f in [-1/8, 1/8] (4t and 4t - k are
// exact in float), then hemisphere.h's polynomials on [-pi/4, pi/4] (error below 1e-7).
SGB_INLINE vec2 sg_cos_sin_turns(float t) {
  float u = 4.0f * (t - floor(t));
  float k = floor(u + 0.5f);
  float f = 1.57079633f * (u - k);
  float c = sgb_cos_quarter(f), s = sgb_sin_quarter(f);
  int quadrant = int(k) & 3;
  if (quadrant == 1) return vec2(-s, c);
  if (quadrant == 2) return vec2(-c, -s);
  if (quadrant == 3) return vec2(s, -c);
  return vec2(c, s);
}

// A direction distributed by the lobe (von Mises-Fisher): theta by the inverse CDF, phi = 2 pi xi.y,
// in the frame of sgb_vertex_frame (Duff et al. 2017) around the axis.
SGB_INLINE vec3 sg_sample_vmf(vec3 axis, float sharpness, vec2 xi) {
  axis = sg_guard_axis(axis);
  vec2 theta = sg_vmf_cos_sin(sharpness, xi.x);
  vec2 phi = sg_cos_sin_turns(xi.y);
  mat3 frame = sgb_vertex_frame(axis);
  return frame[0] * (theta.y * phi.x) + frame[1] * (theta.y * phi.y) + frame[2] * theta.x;
}

// l e^{l (v.p - 1)} / (2 pi (1 - e^-2l)), the lobe normalised over the sphere, in the near-axis form.
SGB_INLINE float sg_vmf_pdf(vec3 v, vec3 axis, float sharpness) {
  float l = sg_clamp_sharpness(sharpness);
  vec3 d = v - axis;
  float x = -0.5f * l * dot(d, d);
  float norm = l / (6.28318531f * -sg_expm1(-2.0f * l));
  return x < -104.0f ? 0.0f : norm * exp(x);
}

SGB_GPU_END

#endif
