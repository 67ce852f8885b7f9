#pragma once
// A pinhole camera: right-handed, +Y up, looking down -Z in its own frame (glTF convention);
// yfov is the vertical field of view.
#include <glm/glm.hpp>

#include "shared/camera.h"

namespace sgb {

struct Camera {
  glm::vec3 eye{1.6f, 1.1f, 2.2f};
  glm::vec3 target{0.0f, 0.3f, 0.0f};
  glm::vec3 up{0.0f, 1.0f, 0.0f};
  float yfov_deg = 40.0f;
};

// The camera's orthonormal frame; throws sgb::InputError when eye == target, up is parallel to
// the view direction, or yfov is outside (0, 180).
struct CameraFrame {
  glm::vec3 forward, right, up;  // unit vectors; right = forward x up
  float tan_half_fov = 0.0f;
};
CameraFrame camera_frame(const Camera& camera);

// Where a world direction lands on a width x height image (pixel centres at +0.5, y down);
// returns false when it points behind the camera.
// The shaders' view of the camera for a width x height image (shared/camera.h). `pixel_offset`:
// where in its pixel every ray goes, from the centre, in pixels ([-0.5, 0.5) each; antialiasing's
// sub-pixel position), kept in right.w and up.w.
gpu::CameraRays camera_ray_basis(const Camera& camera, uint32_t width, uint32_t height,
                                 glm::vec2 pixel_offset = glm::vec2(0.0f));
// The unit direction of pixel (x, y)'s ray (with the basis' pixel offset), as sgb_camera_direction
// (lib/camera.glsl) computes it.
glm::vec3 camera_direction(const gpu::CameraRays& basis, uint32_t x, uint32_t y, uint32_t width, uint32_t height);

bool project_direction(const Camera& camera, uint32_t width, uint32_t height, const glm::vec3& direction, glm::vec2& pixel);

}  // namespace sgb
