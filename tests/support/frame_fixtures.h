#pragma once
// Lighting and bake set-ups the frame's GPU tests share (antialiasing, denoiser, indirect light).
#include <glm/glm.hpp>

#include <algorithm>
#include <span>

#include "bake/bake_service.h"
#include "frame/frame.h"
#include "image/environment_map.h"
#include "scene/scene.h"

namespace sgb::test {

// An 8x4 environment of one constant radiance.
inline EnvironmentMap constant_sky(float value) {
  EnvironmentMap sky;
  sky.path = "constant";
  sky.radiance = ImageF(8, 4, 3);
  std::fill(sky.radiance.texels.begin(), sky.radiance.texels.end(), value);
  return sky;
}

// A sun-like lobe from -x, 50 degrees up (sharpness 3000: traced when traced_shadow_sharpness is
// 1000; it lights floor_and_wall's wall face and floor).
inline gpu::SgLightLobe sun_lobe() {
  return {glm::vec4(glm::normalize(glm::vec3(-0.64f, 0.77f, 0.0f)), 3000.0f), glm::vec4(2000.0f, 2000.0f, 2000.0f, 0.0f)};
}

// The sun and a broad sky lobe.
inline void set_sun_and_sky(FrameRenderer& r) {
  const gpu::SgLightLobe lobes[] = {sun_lobe(), {glm::vec4(0.0f, 1.0f, 0.0f, 2.0f), glm::vec4(0.3f, 0.35f, 0.4f, 0.0f)}};
  r.set_light_lobes(lobes);
}

// Bakes `scene` on the CPU (maps at `resolution`, `terms` PCA terms) and gives the renderer the
// scene, the bake's visibility and its distance maps.
inline void bake_into(FrameRenderer& r, const Scene& scene, uint32_t resolution, uint32_t terms) {
  bake::BakeSettings bs;
  bs.maps.resolution = resolution;
  bs.terms = terms;
  const bake::BakeOutputs baked = bake::run_bake(scene, nullptr, bs);
  r.set_scene(scene);
  r.set_visibility(baked.visibility.resolution, baked.visibility.terms, baked.visibility.mean, baked.visibility.eigenvectors,
                   baked.visibility.coefficients);
  r.set_distance_maps(baked.parameters.map_resolution, baked.terms, baked.parameters.distance_scale, baked.mean,
                      baked.eigenvectors, baked.coefficients);
}

}  // namespace sgb::test
