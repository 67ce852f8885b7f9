#pragma once
// A closed test scene shared by the CPU and the device bake tests.
#include <glm/glm.hpp>

#include "scene/scene.h"

namespace sgb::test {

// A box [-1,1] x [0,2] x [-1,1], faces pointing inwards, the floor a 2x2 grid so that vertex 4 is
// its centre (0, 0, 0) with normal +Y.
inline Scene closed_box() {
  Scene s;
  for (int z = -1; z <= 1; ++z)
    for (int x = -1; x <= 1; ++x) {
      s.positions.push_back(glm::vec3(float(x), 0.0f, float(z)));
      s.normals.push_back(glm::vec3(0, 1, 0));
    }
  for (uint32_t z = 0; z < 2; ++z)
    for (uint32_t x = 0; x < 2; ++x) {
      const uint32_t a = z * 3 + x;
      s.triangles.push_back({a, a + 3, a + 4});
      s.triangles.push_back({a, a + 4, a + 1});
    }
  const auto quad = [&](glm::vec3 a, glm::vec3 b, glm::vec3 c, glm::vec3 d) {
    const uint32_t k = uint32_t(s.positions.size());
    const glm::vec3 n = glm::normalize(glm::cross(b - a, c - a));
    for (const glm::vec3& p : {a, b, c, d}) {
      s.positions.push_back(p);
      s.normals.push_back(n);
    }
    s.triangles.push_back({k, k + 1, k + 2});
    s.triangles.push_back({k, k + 2, k + 3});
  };
  quad({-1, 2, -1}, {1, 2, -1}, {1, 2, 1}, {-1, 2, 1});    // ceiling
  quad({-1, 0, -1}, {-1, 2, -1}, {-1, 2, 1}, {-1, 0, 1});  // x = -1
  quad({1, 0, -1}, {1, 0, 1}, {1, 2, 1}, {1, 2, -1});      // x = +1
  quad({-1, 0, -1}, {1, 0, -1}, {1, 2, -1}, {-1, 2, -1});  // z = -1
  quad({-1, 0, 1}, {-1, 2, 1}, {1, 2, 1}, {1, 0, 1});      // z = +1
  Material m;
  s.materials = {m};
  s.triangle_materials.assign(s.triangles.size(), 0);
  s.bounds_min = glm::vec3(-1, 0, -1);
  s.bounds_max = glm::vec3(1, 2, 1);
  return s;
}

}  // namespace sgb::test
