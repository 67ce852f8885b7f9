#pragma once
// A white floor beside a red (or gold metal) wall, as quad grids: the indirect gather's and the
// antialiasing's GPU tests shade it.
#include <glm/glm.hpp>

#include "scene/scene.h"

namespace sgb {

inline void add_quad_grid(Scene& s, glm::vec3 origin, glm::vec3 du, glm::vec3 dv, uint32_t n, uint32_t material) {
  const uint32_t base = uint32_t(s.positions.size());
  const glm::vec3 normal = glm::normalize(glm::cross(du, dv));
  for (uint32_t j = 0; j <= n; ++j)
    for (uint32_t i = 0; i <= n; ++i) {
      s.positions.push_back(origin + du * (float(i) / n) + dv * (float(j) / n));
      s.normals.push_back(normal);
    }
  for (uint32_t j = 0; j < n; ++j)
    for (uint32_t i = 0; i < n; ++i) {
      const uint32_t a = base + j * (n + 1) + i;
      s.triangles.push_back({a, a + 1, a + n + 2});
      s.triangles.push_back({a, a + n + 2, a + n + 1});
      s.triangle_materials.push_back(material);
      s.triangle_materials.push_back(material);
    }
}

inline Scene floor_and_wall(bool glossy_floor = false, bool metal_wall = false) {
  Scene s;
  s.source = "floor-and-wall";
  // Floor y = 0 from x, z in [-1, 1], normal +y (du x dv = +y); wall x = 0.6, its normal +x: the
  // camera and the sun (from -x) see its back, which the bake does not cover. sg-direct shades that
  // side unshadowed; the object-space fallback shades a hit with its vertices' (front) irradiance,
  // here 0, so in this scene the fallback adds nothing (NOTES.md, issue 7).
  add_quad_grid(s, {-1, 0, 1}, {2, 0, 0}, {0, 0, -2}, 24, 0);
  add_quad_grid(s, {0.6f, 0, 1}, {0, 0, -2}, {0, 1.2f, 0}, 16, 1);
  Material white, red;
  white.base_color = glm::vec3(0.8f);
  red.base_color = glm::vec3(0.8f, 0.05f, 0.05f);
  white.metallic = red.metallic = 0.0f;
  white.roughness = red.roughness = 1.0f;
  if (glossy_floor) {
    white.metallic = 1.0f;
    white.roughness = 0.5f;
  }
  if (metal_wall) {  // gold: no diffuse light at all, only its SG specular lobe
    red.base_color = glm::vec3(1.0f, 0.78f, 0.34f);
    red.metallic = 1.0f;
    red.roughness = 0.3f;
  }
  s.materials = {white, red};
  s.bounds_min = s.bounds_max = s.positions.front();
  for (const glm::vec3& p : s.positions) {
    s.bounds_min = glm::min(s.bounds_min, p);
    s.bounds_max = glm::max(s.bounds_max, p);
  }
  return s;
}

}  // namespace sgb
