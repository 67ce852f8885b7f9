#ifndef SGB_LIB_CAMERA_GLSL
#define SGB_LIB_CAMERA_GLSL
// The camera ray of a pixel (layout and convention: shared/camera.h).

vec3 sgb_camera_direction(CameraRays c, uvec2 pixel, uint width, uint height) {
  vec2 ndc = (vec2(pixel) + 0.5 + vec2(c.right.w, c.up.w)) / vec2(width, height) * 2.0 - 1.0;
  return normalize(c.forward.xyz + ndc.x * c.right.xyz - ndc.y * c.up.xyz);
}

#endif
