#include "bake/visibility.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/error.h"
#include "shared/hemisphere.h"

namespace sgb::bake {

std::vector<float> ssdf_from_map(std::span<const float> map, uint32_t r) {
  const size_t texels = size_t(r) * r;
  if (r == 0 || map.size() != texels)
    throw Error(fmt::format("ssdf: a {}x{} map needs {} values, got {}", r, r, texels, map.size()));
  std::vector<glm::vec3> dirs(texels);
  std::vector<uint32_t> visible, occluded;
  for (uint32_t j = 0; j < r; ++j)
    for (uint32_t i = 0; i < r; ++i) {
      const size_t x = size_t(j) * r + i;
      dirs[x] = gpu::sgb_hemisphere_direction(glm::vec2((i + 0.5f) / r, (j + 0.5f) / r));
      (map[x] == 0.0f ? visible : occluded).push_back(uint32_t(x));
    }
  const float pi = float(std::numbers::pi);
  std::vector<float> out(texels);
  if (occluded.empty() || visible.empty()) {
    std::fill(out.begin(), out.end(), occluded.empty() ? pi : -pi);
    return out;
  }
  const float half_spacing = 0.5f * std::sqrt(2.0f * pi / float(texels));
  for (size_t x = 0; x < texels; ++x) {
    const bool is_visible = map[x] == 0.0f;
    const std::vector<uint32_t>& other = is_visible ? occluded : visible;
    float best = -1.0f;  // the largest cosine: the nearest texel of the other class
    for (uint32_t y : other) best = std::max(best, glm::dot(dirs[x], dirs[y]));
    // The angle from the dot product, accurate for small angles too (via the chord).
    const float chord = std::sqrt(std::max(0.0f, 2.0f - 2.0f * best));
    const float angle = std::max(0.0f, 2.0f * std::asin(std::min(1.0f, 0.5f * chord)) - half_spacing);
    out[x] = is_visible ? angle : -angle;
  }
  return out;
}

}  // namespace sgb::bake
