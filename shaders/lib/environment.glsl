#ifndef SGB_LIB_ENVIRONMENT_GLSL
#define SGB_LIB_ENVIRONMENT_GLSL
// Equirectangular lookup, METHOD.md section 5 (same as Mitsuba 3):
//   u = frac(atan2(d.x, -d.z) / (2 pi)),  v = acos(d.y) / pi,  row 0 = zenith.
// Texels are RGB floats in a storage buffer (plain loads beat emulated texture units on
// lavapipe, PLATFORM.md); filtering is bilinear, wrapping in u and clamping in v.

const float SGB_PI = 3.14159265358979323846;

// atan2 to a few float ULPs. Vulkan lets the built-in atan be off by 4096 ULPs (acos inherits it),
// and lavapipe's is: up to ~1e-3 rad, a sixth of a 1k map's texel, which moved the background
// by 0.5-3% against the reference tracer (tests/gpu/reference_agreement_test.cpp). Range
// reduction to |a| <= tan(pi/12) by atan(a) = pi/6 + atan((sqrt(3) a - 1) / (a + sqrt(3))), then
// the Taylor series to a^11 (truncation below 5e-8 rad).
float sgb_atan2(float y, float x) {
  float ax = abs(x), ay = abs(y);
  float hi = max(ax, ay), lo = min(ax, ay);
  if (hi == 0.0) return 0.0;
  float a = lo / hi;
  float base = 0.0;
  if (a > 0.26794919) {  // tan(pi / 12)
    a = (1.7320508 * a - 1.0) / (a + 1.7320508);
    base = SGB_PI / 6.0;
  }
  float a2 = a * a;
  float t = base + a * (1.0 + a2 * (-1.0 / 3.0 + a2 * (1.0 / 5.0 + a2 * (-1.0 / 7.0 + a2 * (1.0 / 9.0 + a2 * (-1.0 / 11.0))))));
  if (ay > ax) t = 0.5 * SGB_PI - t;
  if (x < 0.0) t = SGB_PI - t;
  return y < 0.0 ? -t : t;
}

vec2 sgb_equirect_uv(vec3 d) {
  float u = sgb_atan2(d.x, -d.z) * (0.5 / SGB_PI);
  u = u - floor(u);
  // acos(d.y) as atan2(|d.xz|, d.y): accurate at the poles too.
  float v = sgb_atan2(length(d.xz), d.y) * (1.0 / SGB_PI);
  return vec2(u, v);
}

// The environment rotated about +Y by angle a (cos_a, sin_a) is looked up in R_y(-a) d.
vec3 sgb_env_rotate(vec3 d, float cos_a, float sin_a) {
  return vec3(cos_a * d.x - sin_a * d.z, d.y, sin_a * d.x + cos_a * d.z);
}

// `texels` must be a float array with 3 floats per texel, row-major; pass it by macro because
// GLSL cannot take buffer arrays as function arguments.
#define SGB_ENV_TEXEL(texels, width, x, y) \
  vec3(texels[3u * ((y) * (width) + (x))], texels[3u * ((y) * (width) + (x)) + 1u], texels[3u * ((y) * (width) + (x)) + 2u])

#define SGB_ENV_BILINEAR(result, texels, width, height, uv)                       \
  {                                                                                \
    vec2 p_ = (uv) * vec2(float(width), float(height)) - 0.5;                      \
    vec2 f_ = floor(p_);                                                           \
    vec2 w_ = p_ - f_;                                                             \
    int x0_ = int(f_.x), y0_ = int(f_.y);                                          \
    uint xa_ = uint((x0_ % int(width) + int(width)) % int(width));                 \
    uint xb_ = uint(((x0_ + 1) % int(width) + int(width)) % int(width));           \
    uint ya_ = uint(clamp(y0_, 0, int(height) - 1));                               \
    uint yb_ = uint(clamp(y0_ + 1, 0, int(height) - 1));                           \
    vec3 t00_ = SGB_ENV_TEXEL(texels, width, xa_, ya_);                            \
    vec3 t10_ = SGB_ENV_TEXEL(texels, width, xb_, ya_);                            \
    vec3 t01_ = SGB_ENV_TEXEL(texels, width, xa_, yb_);                            \
    vec3 t11_ = SGB_ENV_TEXEL(texels, width, xb_, yb_);                            \
    result = mix(mix(t00_, t10_, w_.x), mix(t01_, t11_, w_.x), w_.y);              \
  }

// Radiance arriving from world direction d (rotation and intensity applied).
#define SGB_ENV_RADIANCE(result, texels, lookup, d)                                                  \
  {                                                                                                 \
    vec3 d_env_ = sgb_env_rotate((d), (lookup).rotation_cos, (lookup).rotation_sin);                \
    SGB_ENV_BILINEAR(result, texels, (lookup).width, (lookup).height, sgb_equirect_uv(d_env_));     \
    result *= (lookup).intensity;                                                                   \
  }

#endif
