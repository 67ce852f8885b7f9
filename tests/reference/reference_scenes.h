#pragma once
// Small analytic scenes for the reference tracer's tests, built in code (no files).
#include <cmath>
#include <numbers>

#include "image/image.h"
#include "scene/scene.h"

namespace sgb::test {

inline Material lambert(float albedo) {
  Material m;
  m.name = "lambert";
  m.base_color = glm::vec3(albedo);
  m.metallic = 0.0f;
  m.roughness = 1.0f;
  m.specular = 0.0f;
  return m;
}

inline void finish(Scene& s) {
  s.bounds_min = s.bounds_max = s.positions.empty() ? glm::vec3(0.0f) : s.positions[0];
  for (const glm::vec3& p : s.positions) {
    s.bounds_min = glm::min(s.bounds_min, p);
    s.bounds_max = glm::max(s.bounds_max, p);
  }
  if (s.materials.empty()) s.materials.push_back(lambert(1.0f));
  s.triangle_materials.resize(s.triangles.size(), 0);
}

// A square in the plane y = height, half size `half`, front side facing +Y (or -Y), material `m`.
inline void add_square(Scene& s, float half, float height, bool faces_up, uint32_t material) {
  const uint32_t b = uint32_t(s.positions.size());
  const float n = faces_up ? 1.0f : -1.0f;
  s.positions.insert(s.positions.end(), {{-half, height, -half}, {half, height, -half}, {half, height, half}, {-half, height, half}});
  s.normals.insert(s.normals.end(), 4, glm::vec3(0.0f, n, 0.0f));
  // Counter-clockwise seen from the front: (b, b+3, b+2) turns +Y-facing with these corners.
  if (faces_up) {
    s.triangles.push_back({b, b + 3, b + 2});
    s.triangles.push_back({b, b + 2, b + 1});
  } else {
    s.triangles.push_back({b, b + 1, b + 2});
    s.triangles.push_back({b, b + 2, b + 3});
  }
  s.triangle_materials.resize(s.triangles.size(), material);
}

// A UV sphere with exact normals.
inline void add_sphere(Scene& s, glm::vec3 centre, float radius, uint32_t segments, uint32_t material) {
  const uint32_t rings = segments / 2, sectors = segments, base = uint32_t(s.positions.size());
  for (uint32_t r = 0; r <= rings; ++r)
    for (uint32_t k = 0; k <= sectors; ++k) {
      const double theta = std::numbers::pi * r / rings, phi = 2.0 * std::numbers::pi * k / sectors;
      const glm::vec3 n(float(std::sin(theta) * std::cos(phi)), float(std::cos(theta)), float(-std::sin(theta) * std::sin(phi)));
      s.positions.push_back(centre + radius * n);
      s.normals.push_back(n);
    }
  for (uint32_t r = 0; r < rings; ++r)
    for (uint32_t k = 0; k < sectors; ++k) {
      const uint32_t a = base + r * (sectors + 1) + k, b = a + sectors + 1;
      if (r != 0) s.triangles.push_back({a, b, a + 1});
      if (r != rings - 1) s.triangles.push_back({a + 1, b, b + 1});
    }
  s.triangle_materials.resize(s.triangles.size(), material);
}

inline ImageF constant_environment(float value, uint32_t w = 16, uint32_t h = 8) {
  ImageF env(w, h, 3);
  for (float& t : env.texels) t = value;
  return env;
}

}  // namespace sgb::test
