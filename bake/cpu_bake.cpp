#include "bake/cpu_bake.h"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <thread>
#include <vector>

#include "core/error.h"
#include "shared/hemisphere.h"

namespace sgb::bake {

float default_distance_scale(const Scene& scene) {
  return 0.1f * glm::length(scene.bounds_max - scene.bounds_min);
}

float default_normal_offset(const Scene& scene) {
  return 1e-5f * glm::length(scene.bounds_max - scene.bounds_min);
}

std::vector<glm::vec3> bake_origins(const Scene& scene, float offset) {
  const size_t n = scene.positions.size();
  std::vector<glm::dvec3> centroid_sum(n, glm::dvec3(0.0));
  std::vector<uint32_t> uses(n, 0);
  for (const glm::uvec3& t : scene.triangles) {
    const glm::dvec3 c = (glm::dvec3(scene.positions[t.x]) + glm::dvec3(scene.positions[t.y]) +
                          glm::dvec3(scene.positions[t.z])) / 3.0;
    for (uint32_t v : {t.x, t.y, t.z}) {
      centroid_sum[v] += c;
      ++uses[v];
    }
  }
  std::vector<glm::vec3> origins(n);
  for (size_t v = 0; v < n; ++v) {
    const glm::vec3 p = scene.positions[v], nrm = scene.normals[v];
    glm::vec3 o = p + offset * nrm;
    if (uses[v] > 0) {
      glm::dvec3 d = centroid_sum[v] / double(uses[v]) - glm::dvec3(p);
      d -= glm::dot(d, glm::dvec3(nrm)) * glm::dvec3(nrm);
      const double len = glm::length(d);
      if (len > 0.0) o += glm::vec3(d * (std::min(double(offset), 0.25 * len) / len));
    }
    origins[v] = o;
  }
  return origins;
}

uint64_t bake_maps_embree(const Scene& scene, const EmbreeScene& embree, const MapBakeSettings& st, uint32_t first,
                          uint32_t count, std::span<float> out) {
  const float offset = st.normal_offset > 0.0f ? st.normal_offset : default_normal_offset(scene);
  return bake_maps_embree(scene, embree, st, bake_origins(scene, offset), first, count, out);
}

uint64_t bake_maps_embree(const Scene& scene, const EmbreeScene& embree, const MapBakeSettings& st,
                          std::span<const glm::vec3> origins, uint32_t first, uint32_t count, std::span<float> out) {
  const uint32_t r = st.resolution;
  const size_t texels = size_t(r) * r;
  if (r == 0) throw Error("bake: map resolution 0; expected at least 1");
  if (uint64_t(first) + count > scene.positions.size())
    throw Error(fmt::format("bake: vertices {}..{} are outside the scene's {} vertices", first,
                            uint64_t(first) + count, scene.positions.size()));
  if (out.size() != texels * count)
    throw Error(fmt::format("bake: output holds {} floats, expected {} ({} vertices x {} texels)", out.size(),
                            texels * count, count, texels));
  if (origins.size() != scene.positions.size())
    throw Error(fmt::format("bake: {} ray origins for the scene's {} vertices; expected one per vertex", origins.size(),
                            scene.positions.size()));
  const float scale = st.distance_scale > 0.0f ? st.distance_scale : default_distance_scale(scene);

  // The local directions of the texel centres are the same for every vertex.
  std::vector<glm::vec3> local(texels);
  for (uint32_t j = 0; j < r; ++j)
    for (uint32_t i = 0; i < r; ++i)
      local[size_t(j) * r + i] = gpu::sgb_hemisphere_direction(glm::vec2((i + 0.5f) / r, (j + 0.5f) / r));

  const uint32_t threads = st.threads ? st.threads : std::max(1u, std::thread::hardware_concurrency());
  std::atomic<uint32_t> next{0};
  std::vector<std::thread> pool;
  for (uint32_t t = 0; t < threads; ++t)
    pool.emplace_back([&] {
      set_embree_thread_flags();
      for (uint32_t k; (k = next.fetch_add(1)) < count;) {
        const uint32_t v = first + k;
        const glm::vec3 n = scene.normals[v];
        const glm::mat3 frame = gpu::sgb_vertex_frame(n);
        const glm::vec3 origin = origins[v];
        float* row = out.data() + size_t(k) * texels;
        // Packets of 8 neighbouring texels: coherent rays from one point. rtcIntersect8 with the
        // coherent flag ran 17.7 Mrays/s against 8.1 for rtcIntersect1 (bench_bake, paper scene).
        if (!st.embree_packets) {
          for (size_t x = 0; x < texels; ++x) {
            const gpu::RayHit hit = embree.intersect(gpu::Ray{glm::vec4(origin, 0.0f), glm::vec4(frame * local[x], INFINITY)});
            row[x] = hit.triangle == SGB_BVH_INVALID ? 0.0f : gpu::sgb_encode_distance(hit.t, scale);
          }
          continue;
        }
        gpu::Ray rays[8];
        gpu::RayHit hits[8];
        for (size_t x0 = 0; x0 < texels; x0 += 8) {
          const uint32_t n8 = uint32_t(std::min<size_t>(8, texels - x0));
          for (uint32_t q = 0; q < n8; ++q)
            rays[q] = gpu::Ray{glm::vec4(origin, 0.0f), glm::vec4(frame * local[x0 + q], INFINITY)};
          embree.intersect8(rays, hits, n8);
          for (uint32_t q = 0; q < n8; ++q)
            row[x0 + q] = hits[q].triangle == SGB_BVH_INVALID ? 0.0f : gpu::sgb_encode_distance(hits[q].t, scale);
        }
      }
    });
  for (auto& t : pool) t.join();
  return uint64_t(count) * texels;
}

}  // namespace sgb::bake
