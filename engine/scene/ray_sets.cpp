#include "scene/ray_sets.h"

#include <bit>
#include <cmath>
#include <limits>
#include <random>

namespace sgb::raysets {

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

gpu::Ray make_ray(glm::vec3 o, glm::vec3 d, float t_min = 0.0f, float t_max = kInf) {
  return gpu::Ray{glm::vec4(o, t_min), glm::vec4(d, t_max)};
}

glm::vec3 uniform_sphere(std::mt19937_64& rng) {
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  const float z = 1.0f - 2.0f * u(rng);
  const float r = std::sqrt(std::max(0.0f, 1.0f - z * z));
  const float phi = 2.0f * float(M_PI) * u(rng);
  return {r * std::cos(phi), r * std::sin(phi), z};
}

void basis(glm::vec3 n, glm::vec3& t, glm::vec3& b) {
  // Duff et al. 2017, "Building an orthonormal basis, revisited".
  const float s = std::copysign(1.0f, n.z);
  const float a = -1.0f / (s + n.z);
  const float c = n.x * n.y * a;
  t = {1.0f + s * n.x * n.x * a, s * c, -s * n.x};
  b = {c, s + n.y * n.y * a, -n.y};
}

// A cosine-distributed unit direction about the unit normal n.
glm::vec3 cosine_direction(glm::vec3 n, std::mt19937_64& rng) {
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  glm::vec3 t, b;
  basis(n, t, b);
  const float r = std::sqrt(u(rng)), phi = 2.0f * float(M_PI) * u(rng);
  return glm::normalize(r * std::cos(phi) * t + r * std::sin(phi) * b + std::sqrt(std::max(0.0f, 1.0f - r * r)) * n);
}

struct SurfacePoint {
  glm::vec3 p, ng;
  bool ok = false;
};

SurfacePoint random_surface_point(std::span<const glm::vec3> pos, std::span<const glm::uvec3> tris, std::mt19937_64& rng) {
  std::uniform_int_distribution<size_t> pick(0, tris.size() - 1);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  const glm::uvec3 t = tris[pick(rng)];
  const glm::vec3 a = pos[t.x], b = pos[t.y], c = pos[t.z];
  glm::vec3 n = glm::cross(b - a, c - a);
  const float len = glm::length(n);
  if (!(len > 0.0f)) return {};
  float r1 = u(rng), r2 = u(rng);
  if (r1 + r2 > 1.0f) r1 = 1.0f - r1, r2 = 1.0f - r2;
  return {a + r1 * (b - a) + r2 * (c - a), n / len, true};
}

}  // namespace

glm::vec3 offset_ray_origin(glm::vec3 p, glm::vec3 ng) {
  constexpr float kOrigin = 1.0f / 32.0f, kFloatScale = 1.0f / 65536.0f, kIntScale = 256.0f;
  glm::vec3 out;
  for (int i = 0; i < 3; ++i) {
    const int of = int(kIntScale * ng[i]);
    const float pi = std::bit_cast<float>(std::bit_cast<int32_t>(p[i]) + (p[i] < 0.0f ? -of : of));
    out[i] = std::fabs(p[i]) < kOrigin ? p[i] + kFloatScale * ng[i] : pi;
  }
  return out;
}

std::vector<gpu::Ray> camera_rays(const Camera& camera, uint32_t width, uint32_t height, uint32_t tile) {
  const gpu::CameraRays basis = camera_ray_basis(camera, width, height);
  std::vector<gpu::Ray> rays;
  rays.reserve(size_t(width) * height);
  auto ray = [&](uint32_t x, uint32_t y) { return make_ray(camera.eye, camera_direction(basis, x, y, width, height)); };
  // Morton order inside a tile: any 2^k consecutive rays form a compact block (8 rays: 4x2), so
  // a subgroup's rays stay close whatever its size.
  const uint32_t tile_pixels = tile * tile;
  for (uint32_t ty = 0; ty < height; ty += tile)
    for (uint32_t tx = 0; tx < width; tx += tile)
      for (uint32_t m = 0; m < tile_pixels; ++m) {
        uint32_t x = 0, y = 0;
        for (uint32_t bit = 0; (1u << (2 * bit)) < tile_pixels; ++bit) {
          x |= ((m >> (2 * bit)) & 1u) << bit;
          y |= ((m >> (2 * bit + 1)) & 1u) << bit;
        }
        if (tx + x < width && ty + y < height) rays.push_back(ray(tx + x, ty + y));
      }
  return rays;
}

std::vector<gpu::Ray> random_rays(glm::vec3 lo, glm::vec3 hi, size_t count, uint64_t seed, float margin) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  const glm::vec3 size = hi - lo;
  std::vector<gpu::Ray> rays(count);
  for (auto& r : rays) {
    const glm::vec3 o = lo - margin * size + glm::vec3(u(rng), u(rng), u(rng)) * size * (1.0f + 2.0f * margin);
    r = make_ray(o, uniform_sphere(rng));
  }
  return rays;
}

std::vector<gpu::Ray> axis_aligned_rays(glm::vec3 lo, glm::vec3 hi, size_t count, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::uniform_int_distribution<int> axis(0, 5);
  std::vector<gpu::Ray> rays(count);
  for (auto& r : rays) {
    const glm::vec3 o = lo + glm::vec3(u(rng), u(rng), u(rng)) * (hi - lo);
    const int a = axis(rng);
    glm::vec3 d(0.0f);
    d[a % 3] = a < 3 ? 1.0f : -1.0f;
    r = make_ray(o, d);
  }
  return rays;
}

std::vector<gpu::Ray> grazing_rays(std::span<const glm::vec3> pos, std::span<const glm::uvec3> tris, size_t count,
                                   uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<gpu::Ray> rays;
  rays.reserve(count);
  while (rays.size() < count) {
    const SurfacePoint s = random_surface_point(pos, tris, rng);
    if (!s.ok) continue;
    glm::vec3 t, b;
    basis(s.ng, t, b);
    const float phi = 2.0f * float(M_PI) * u(rng);
    const float elevation = 0.01f * u(rng);  // radians above the plane: up to about 0.57 degrees
    const glm::vec3 d = glm::normalize(std::cos(phi) * t + std::sin(phi) * b + std::tan(elevation) * s.ng);
    rays.push_back(make_ray(offset_ray_origin(s.p, s.ng), d));
  }
  return rays;
}

std::vector<gpu::Ray> surface_hemisphere_rays(std::span<const glm::vec3> pos, std::span<const glm::uvec3> tris, size_t count,
                                              uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<gpu::Ray> rays;
  rays.reserve(count);
  while (rays.size() < count) {
    const SurfacePoint s = random_surface_point(pos, tris, rng);
    if (!s.ok) continue;
    rays.push_back(make_ray(offset_ray_origin(s.p, s.ng), cosine_direction(s.ng, rng)));
  }
  return rays;
}

std::vector<gpu::Ray> hemisphere_rays_from_hits(std::span<const gpu::Ray> incoming, std::span<const gpu::RayHit> hits,
                                                std::span<const glm::vec3> pos, std::span<const glm::uvec3> tris,
                                                uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<gpu::Ray> rays;
  for (size_t i = 0; i < incoming.size(); ++i) {
    if (hits[i].triangle == SGB_BVH_INVALID) continue;
    const glm::uvec3 t = tris[hits[i].triangle];
    const glm::vec3 a = pos[t.x], b = pos[t.y], c = pos[t.z];
    glm::vec3 ng = glm::normalize(glm::cross(b - a, c - a));
    if (glm::dot(ng, glm::vec3(incoming[i].direction_tmax)) > 0.0f) ng = -ng;
    const glm::vec3 p = (1.0f - hits[i].u - hits[i].v) * a + hits[i].u * b + hits[i].v * c;
    rays.push_back(make_ray(offset_ray_origin(p, ng), cosine_direction(ng, rng)));
  }
  return rays;
}

std::vector<gpu::Ray> edge_vertex_rays(std::span<const glm::vec3> pos, std::span<const glm::uvec3> tris, glm::vec3 lo,
                                       glm::vec3 hi, size_t count, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::uniform_int_distribution<size_t> pick(0, tris.size() - 1);
  const glm::vec3 size = hi - lo;
  std::vector<gpu::Ray> rays(count);
  for (size_t i = 0; i < count; ++i) {
    const glm::uvec3 t = tris[pick(rng)];
    const int k = int(i % 6);
    // Even: a vertex; odd: a point on an edge.
    const glm::vec3 a = pos[t[k % 3]], b = pos[t[(k + 1) % 3]];
    const glm::vec3 target = (k % 2 == 0) ? a : a + u(rng) * (b - a);
    const glm::vec3 o = lo - 0.25f * size + glm::vec3(u(rng), u(rng), u(rng)) * size * 1.5f;
    rays[i] = make_ray(o, glm::normalize(target - o));
  }
  return rays;
}

}  // namespace sgb::raysets

namespace sgb::raysets {

TriangleSoup procedural_scene(uint32_t segments) {
  TriangleSoup s;
  auto quad = [&](uint32_t a, uint32_t b, uint32_t c, uint32_t d) {
    s.triangles.push_back({a, b, c});
    s.triangles.push_back({a, c, d});
  };
  // Sphere.
  const uint32_t rings = std::max(2u, segments / 2), sectors = std::max(3u, segments);
  const uint32_t base = 0;
  for (uint32_t r = 0; r <= rings; ++r)
    for (uint32_t k = 0; k <= sectors; ++k) {
      const float theta = float(M_PI) * float(r) / float(rings), phi = 2.0f * float(M_PI) * float(k) / float(sectors);
      s.positions.push_back(glm::vec3(0.0f, 0.5f, 0.0f) +
                            0.5f * glm::vec3(std::sin(theta) * std::cos(phi), std::cos(theta), -std::sin(theta) * std::sin(phi)));
    }
  for (uint32_t r = 0; r < rings; ++r)
    for (uint32_t k = 0; k < sectors; ++k) {
      const uint32_t a = base + r * (sectors + 1) + k, b = a + sectors + 1;
      if (r != 0) s.triangles.push_back({a, b, a + 1});
      if (r != rings - 1) s.triangles.push_back({a + 1, b, b + 1});
    }
  // Floor grid, y = 0, x and z in [-1.5, 1.5].
  const uint32_t n = segments / 2, floor_base = uint32_t(s.positions.size());
  for (uint32_t z = 0; z <= n; ++z)
    for (uint32_t x = 0; x <= n; ++x)
      s.positions.push_back({-1.5f + 3.0f * float(x) / float(n), 0.0f, -1.5f + 3.0f * float(z) / float(n)});
  for (uint32_t z = 0; z < n; ++z)
    for (uint32_t x = 0; x < n; ++x) {
      const uint32_t a = floor_base + z * (n + 1) + x;
      quad(a, a + n + 1, a + n + 2, a + 1);
    }
  // A 0.5 cube centred at (0.9, 0.25, -0.6), faces with their own vertices.
  const glm::vec3 c(0.9f, 0.25f, -0.6f);
  for (int axis = 0; axis < 3; ++axis)
    for (int sgn = -1; sgn <= 1; sgn += 2) {
      glm::vec3 nrm(0.0f), u(0.0f), v(0.0f);
      nrm[axis] = float(sgn);
      u[(axis + 1) % 3] = 0.25f;
      v[(axis + 2) % 3] = 0.25f * float(sgn);
      const uint32_t b0 = uint32_t(s.positions.size());
      const glm::vec3 o = c + 0.25f * nrm;
      s.positions.push_back(o - u - v);
      s.positions.push_back(o + u - v);
      s.positions.push_back(o + u + v);
      s.positions.push_back(o - u + v);
      quad(b0, b0 + 1, b0 + 2, b0 + 3);
    }
  return s;
}

}  // namespace sgb::raysets
