// bench_cube: what rendering a cube map and resampling it costs in accuracy, against tracing the
// hemisphere map's own directions (what the bake does; NOTES.md, issue 5). For sample vertices
// of a scene: trace the upper half of a cube map in the vertex frame (+Z face whole, the upper
// halves of the four side faces: 3 F^2 rays) with Embree, extract the R x R equal-area map by
// nearest and by bilinear lookups of the encoded distance on the face each direction falls on,
// and compare with the rays traced in the map's directions: median relative distance error, the
// share of hits within 1%, and hit/miss disagreements. CPU only; a measurement, not a test.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "bake/cpu_bake.h"
#include "core/error.h"
#include "shared/hemisphere.h"
#include "tool_common.h"

using namespace sgb;

namespace {

// Face f: 0 +Z, 1 +X, 2 -X, 3 +Y, 4 -Y (vertex frame). Face coordinates (a, b) in [-1, 1].
glm::vec3 face_direction(int f, float a, float b) {
  switch (f) {
    case 0: return glm::vec3(a, b, 1.0f);
    case 1: return glm::vec3(1.0f, a, b);
    case 2: return glm::vec3(-1.0f, a, b);
    case 3: return glm::vec3(a, 1.0f, b);
    default: return glm::vec3(a, -1.0f, b);
  }
}

void direction_to_face(const glm::vec3& d, int& f, float& a, float& b) {
  const glm::vec3 m = glm::abs(d);
  if (m.z >= m.x && m.z >= m.y) f = 0, a = d.x / m.z, b = d.y / m.z;
  else if (m.x >= m.y) f = d.x > 0 ? 1 : 2, a = d.y / m.x, b = d.z / m.x;
  else f = d.y > 0 ? 3 : 4, a = d.x / m.y, b = d.z / m.y;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"sgbounce benchmark: cube map plus resampling against direct hemisphere rays", "bench_cube"};
  std::string scene_path = SGB_DEFAULT_SCENE;
  uint32_t resolution = 128, vertices = 200;
  std::vector<uint32_t> faces = {64, 128, 256};
  app.add_option("--scene,-s", scene_path, "scene manifest")->capture_default_str();
  app.add_option("--resolution,-r", resolution, "hemisphere map resolution R")->capture_default_str();
  app.add_option("--faces", faces, "cube face resolutions F")->capture_default_str();
  app.add_option("--vertices,-n", vertices, "sample vertices, spread over the scene")->capture_default_str();
  return tools::run(app, argc, argv, [&]() -> int {
    tools::LoadedScene loaded = tools::load_scene_and_environment(scene_path, 0, 0);
    if (!loaded.scene) throw InputError(fmt::format("{}: no glTF scene", scene_path));
    const Scene& scene = *loaded.scene;
    const EmbreeScene embree(scene.positions, scene.triangles);
    const float scale = bake::default_distance_scale(scene), offset = bake::default_normal_offset(scene);
    const uint32_t total = uint32_t(scene.positions.size());
    const size_t texels = size_t(resolution) * resolution;
    bake::MapBakeSettings st;
    st.resolution = resolution;
    std::vector<float> truth(texels);
    fmt::print("bench_cube: scene '{}', {} vertices, {}x{} maps against cube maps (upper half, 3 F^2 rays)\n",
               loaded.manifest.name, vertices, resolution, resolution);
    fmt::print("  {:>5} {:>10} {:>9} {:>14} {:>12} {:>16}\n", "F", "lookup", "rays/map", "median_rel", "within_1%",
               "miss_disagree");
    for (uint32_t F : faces) {
      for (int bilinear = 0; bilinear < 2; ++bilinear) {
        std::vector<double> rel;
        uint64_t disagree = 0, compared = 0;
        std::vector<float> cube(5 * size_t(F) * F, 0.0f);
        for (uint32_t k = 0; k < vertices; ++k) {
          const uint32_t v = uint32_t(uint64_t(k) * (total - 1) / std::max(1u, vertices - 1));
          bake::bake_maps_embree(scene, embree, st, v, 1, truth);
          const glm::vec3 n = scene.normals[v];
          const glm::mat3 frame = gpu::sgb_vertex_frame(n);
          const glm::vec3 origin = scene.positions[v] + offset * n;
          // Trace the cube texels with b >= 0 on the side faces (local z >= 0) and all of +Z.
          for (int f = 0; f < 5; ++f)
            for (uint32_t j = 0; j < F; ++j)
              for (uint32_t i = 0; i < F; ++i) {
                const float a = -1.0f + (i + 0.5f) * 2.0f / F, b = -1.0f + (j + 0.5f) * 2.0f / F;
                if (f != 0 && b < -2.0f / F) continue;  // lower half (keep one row below z = 0 for filtering)
                const glm::vec3 d = frame * glm::normalize(face_direction(f, a, b));
                const gpu::RayHit h = embree.intersect(gpu::Ray{glm::vec4(origin, 0.0f), glm::vec4(d, INFINITY)});
                cube[(size_t(f) * F + j) * F + i] = h.triangle == SGB_BVH_INVALID ? 0.0f : gpu::sgb_encode_distance(h.t, scale);
              }
          for (uint32_t j = 0; j < resolution; ++j)
            for (uint32_t i = 0; i < resolution; ++i) {
              const glm::vec3 l = gpu::sgb_hemisphere_direction(glm::vec2((i + 0.5f) / resolution, (j + 0.5f) / resolution));
              int f;
              float a, b;
              direction_to_face(l, f, a, b);
              const float x = (a + 1.0f) * 0.5f * F - 0.5f, y = (b + 1.0f) * 0.5f * F - 0.5f;
              float value;
              const auto at = [&](int xi, int yi) {
                xi = std::clamp(xi, 0, int(F) - 1), yi = std::clamp(yi, 0, int(F) - 1);
                return cube[(size_t(f) * F + yi) * F + xi];
              };
              if (!bilinear) {
                value = at(int(std::lround(x)), int(std::lround(y)));
              } else {
                const int x0 = int(std::floor(x)), y0 = int(std::floor(y));
                const float wx = x - x0, wy = y - y0;
                value = (1 - wy) * ((1 - wx) * at(x0, y0) + wx * at(x0 + 1, y0)) + wy * ((1 - wx) * at(x0, y0 + 1) + wx * at(x0 + 1, y0 + 1));
              }
              const float t = truth[size_t(j) * resolution + i];
              ++compared;
              if ((t > 0.0f) != (value > 0.0f)) {
                ++disagree;
                continue;
              }
              if (t <= 0.0f) continue;
              const double dt = gpu::sgb_decode_distance(t, scale, 0.0f), dv = gpu::sgb_decode_distance(value, scale, 0.0f);
              rel.push_back(std::abs(dv - dt) / std::max(dt, 1e-6));
            }
        }
        std::sort(rel.begin(), rel.end());
        const double within = double(std::lower_bound(rel.begin(), rel.end(), 0.01) - rel.begin()) / double(rel.size());
        fmt::print("  {:>5} {:>10} {:>9} {:>14.3e} {:>11.3f}% {:>15.3f}%\n", F, bilinear ? "bilinear" : "nearest",
                   3 * F * F, rel[rel.size() / 2], 100.0 * within, 100.0 * double(disagree) / double(compared));
      }
    }
    fmt::print("  (direct hemisphere rays: {} per map, exact by construction)\n", texels);
    return 0;
  });
}
