#include "scene/camera.h"

#include <cmath>
#include <string>

#include "core/error.h"

namespace sgb {

CameraFrame camera_frame(const Camera& c) {
  glm::vec3 view = c.target - c.eye;
  if (!(glm::dot(view, view) > 1e-20f)) throw InputError("camera: eye and target coincide; move the target away from the eye");
  if (!(c.yfov_deg > 0.0f && c.yfov_deg < 180.0f))
    throw InputError("camera: yfov_deg is " + std::to_string(c.yfov_deg) + ", expected a value in (0, 180) degrees");
  CameraFrame f;
  f.forward = glm::normalize(view);
  glm::vec3 r = glm::cross(f.forward, c.up);
  if (!(glm::dot(r, r) > 1e-12f)) throw InputError("camera: the up vector is parallel to the view direction; choose another up");
  f.right = glm::normalize(r);
  f.up = glm::cross(f.right, f.forward);
  f.tan_half_fov = std::tan(glm::radians(c.yfov_deg) * 0.5f);
  return f;
}

bool project_direction(const Camera& camera, uint32_t width, uint32_t height, const glm::vec3& d, glm::vec2& pixel) {
  CameraFrame f = camera_frame(camera);
  float z = glm::dot(d, f.forward);
  if (z <= 0.0f) return false;
  float aspect = float(width) / float(height);
  float ndc_x = glm::dot(d, f.right) / z / (f.tan_half_fov * aspect);
  float ndc_y = glm::dot(d, f.up) / z / f.tan_half_fov;
  pixel.x = (ndc_x + 1.0f) * 0.5f * float(width);
  pixel.y = (1.0f - ndc_y) * 0.5f * float(height);
  return true;
}

gpu::CameraRays camera_ray_basis(const Camera& camera, uint32_t width, uint32_t height, glm::vec2 pixel_offset) {
  const CameraFrame f = camera_frame(camera);
  const float aspect = float(width) / float(height);
  return gpu::CameraRays{glm::vec4(camera.eye, 1.0f), glm::vec4(f.right * f.tan_half_fov * aspect, pixel_offset.x),
                         glm::vec4(f.up * f.tan_half_fov, pixel_offset.y), glm::vec4(f.forward, 0.0f)};
}

glm::vec3 camera_direction(const gpu::CameraRays& c, uint32_t x, uint32_t y, uint32_t width, uint32_t height) {
  const float ndc_x = (float(x) + 0.5f + c.right.w) / float(width) * 2.0f - 1.0f;
  const float ndc_y = (float(y) + 0.5f + c.up.w) / float(height) * 2.0f - 1.0f;
  return glm::normalize(glm::vec3(c.forward) + ndc_x * glm::vec3(c.right) - ndc_y * glm::vec3(c.up));
}

}  // namespace sgb
