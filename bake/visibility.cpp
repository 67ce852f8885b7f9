#include "bake/visibility.h"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <numbers>
#include <string>
#include <thread>

#include "core/error.h"
#include "shared/bake_visibility.h"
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
    // The angle from the dot product, accurate for small angles too (via the chord), in double:
    // near theta = pi a float asin of the rounded chord is off by up to 5.8e-5 rad.
    const double chord = std::sqrt(std::max(0.0, 2.0 - 2.0 * double(best)));
    const float angle = std::max(0.0f, float(2.0 * std::asin(std::min(1.0, 0.5 * chord))) - half_spacing);
    out[x] = is_visible ? angle : -angle;
  }
  return out;
}

uint32_t default_visibility_resolution(uint32_t map_resolution) { return std::min(32u, map_resolution); }

void check_visibility_resolution(uint32_t r, uint32_t rv) {
  if (r == 0) throw InputError("visibility: map resolution 0; expected at least 1");
  if (rv != 0 && r % rv == 0) return;
  std::string divisors;
  for (uint32_t d = 1; d <= r; ++d)
    if (r % d == 0) divisors += (divisors.empty() ? "" : ", ") + std::to_string(d);
  throw InputError(fmt::format("visibility resolution {} {} the map resolution {}: a visibility texel is a block of "
                               "map texels, so choose a divisor of {} ({})",
                               rv, rv == 0 ? "is 0, not a divisor of" : "does not divide", r, r, divisors));
}

std::vector<uint8_t> visibility_mask(std::span<const float> map, uint32_t r, uint32_t rv) {
  check_visibility_resolution(r, rv);
  if (map.size() != size_t(r) * r)
    throw Error(fmt::format("visibility mask: a {}x{} map needs {} values, got {}", r, r, size_t(r) * r, map.size()));
  const uint32_t f = r / rv;
  std::vector<uint8_t> mask(size_t(rv) * rv);
  for (uint32_t cj = 0; cj < rv; ++cj)
    for (uint32_t ci = 0; ci < rv; ++ci) {
      uint32_t visible = 0;
      for (uint32_t y = 0; y < f; ++y) {
        const float* row = map.data() + size_t(cj * f + y) * r + size_t(ci) * f;
        for (uint32_t x = 0; x < f; ++x) visible += row[x] == 0.0f;
      }
      mask[size_t(cj) * rv + ci] = 2 * visible >= f * f ? 1 : 0;
    }
  return mask;
}

namespace {

// Directions as a structure of arrays, so the inner loop loads 4 or 8 consecutive floats per axis.
struct Directions {
  std::vector<float> x, y, z;
  void push(float a, float b, float c) {
    x.push_back(a);
    y.push_back(b);
    z.push_back(c);
  }
  size_t size() const { return x.size(); }
};

// GCC/Clang vector extensions: 4 lanes (SSE2, the project's baseline: no -march) and, where the
// CPU has it, 8 (AVX2, picked at load time by function multiversioning). AVX2 does not enable
// FMA, so every lane computes a*b + c*d + e*f with the reference's glm::dot roundings: the same
// largest dot product, bit for bit. (8 lanes compiled for SSE2 alone are worse than 4: GCC
// splits the compare-and-select lane by lane, 10-20x slower, measured.)
using Float4 = float __attribute__((vector_size(16)));
using Float8 = float __attribute__((vector_size(32)));

// best[q] = max(best[q], max over b of dot(query q, boundary b)), for query counts padded to a
// multiple of 16: 16 queries per sweep over the boundary, each entry broadcast, 16 / lanes
// independent max chains.
template <class V>
__attribute__((always_inline)) inline void max_dot_lanes(const float* qx, const float* qy, const float* qz,
                                                         size_t queries, const float* bx, const float* by,
                                                         const float* bz, size_t boundary, float* best) {
  constexpr size_t lanes = sizeof(V) / sizeof(float), vectors = 16 / lanes;
  for (size_t q = 0; q < queries; q += 16) {
    V x[vectors], y[vectors], z[vectors], m[vectors];
    for (size_t k = 0; k < vectors; ++k) {
      std::memcpy(&x[k], qx + q + k * lanes, sizeof(V));
      std::memcpy(&y[k], qy + q + k * lanes, sizeof(V));
      std::memcpy(&z[k], qz + q + k * lanes, sizeof(V));
      std::memcpy(&m[k], best + q + k * lanes, sizeof(V));
    }
    for (size_t b = 0; b < boundary; ++b) {
      const float ex = bx[b], ey = by[b], ez = bz[b];
      for (size_t k = 0; k < vectors; ++k) {
        const V d = x[k] * ex + y[k] * ey + z[k] * ez;
        m[k] = d > m[k] ? d : m[k];
      }
    }
    for (size_t k = 0; k < vectors; ++k) std::memcpy(best + q + k * lanes, &m[k], sizeof(V));
  }
}

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
__attribute__((target("avx2"))) void max_dot(const float* qx, const float* qy, const float* qz, size_t queries,
                                             const float* bx, const float* by, const float* bz, size_t boundary,
                                             float* best) {
  max_dot_lanes<Float8>(qx, qy, qz, queries, bx, by, bz, boundary, best);
}
__attribute__((target("default")))
#endif
void max_dot(const float* qx, const float* qy, const float* qz, size_t queries, const float* bx, const float* by,
             const float* bz, size_t boundary, float* best) {
  max_dot_lanes<Float4>(qx, qy, qz, queries, bx, by, bz, boundary, best);
}

}  // namespace

BoundarySsdf::BoundarySsdf(uint32_t r) : r_(r) {
  if (r == 0) throw InputError("ssdf: resolution 0; expected at least 1");
  const size_t texels = size_t(r) * r;
  half_spacing_ = 0.5f * std::sqrt(2.0f * float(std::numbers::pi) / float(texels));
  x_.resize(texels), y_.resize(texels), z_.resize(texels);
  for (uint32_t j = 0; j < r; ++j)
    for (uint32_t i = 0; i < r; ++i) {
      const glm::vec3 d = gpu::sgb_hemisphere_direction(glm::vec2((i + 0.5f) / r, (j + 0.5f) / r));
      const size_t t = size_t(j) * r + i;
      x_[t] = d.x, y_[t] = d.y, z_[t] = d.z;
    }
}

BoundarySsdf::Stats BoundarySsdf::compute(std::span<const uint8_t> mask, std::span<float> out) const {
  const uint32_t r = r_;
  const size_t texels = size_t(r) * r;
  if (mask.size() != texels || out.size() != texels)
    throw Error(fmt::format("ssdf: a {}x{} mask needs {} values in and out, got {} and {}", r, r, texels, mask.size(),
                            out.size()));
  Stats stats;
  for (uint8_t m : mask) stats.visible += m != 0;
  const float pi = float(std::numbers::pi);
  if (stats.visible == 0 || stats.visible == texels) {
    std::fill(out.begin(), out.end(), stats.visible ? pi : -pi);
    return stats;
  }
  // Per class c (0 occluded, 1 visible): its texels (the queries) and its boundary texels.
  std::vector<uint32_t> texel_of[2];
  Directions queries[2], boundary[2];
  for (uint32_t j = 0; j < r; ++j)
    for (uint32_t i = 0; i < r; ++i) {
      const size_t t = size_t(j) * r + i;
      const bool c = mask[t] != 0;
      texel_of[c].push_back(uint32_t(t));
      queries[c].push(x_[t], y_[t], z_[t]);
      // A boundary texel: an 8-neighbour inside the square of the other class.
      bool edge = false;
      for (uint32_t nj = j ? j - 1 : 0; nj <= std::min(j + 1, r - 1); ++nj)
        for (uint32_t ni = i ? i - 1 : 0; ni <= std::min(i + 1, r - 1); ++ni)
          edge = edge || (mask[size_t(nj) * r + ni] != 0) != c;
      if (edge) boundary[c].push(x_[t], y_[t], z_[t]);
    }
  stats.boundary = boundary[0].size() + boundary[1].size();
  std::vector<float> best;
  for (int c = 0; c < 2; ++c) {
    Directions& q = queries[c];
    const Directions& b = boundary[1 - c];
    const size_t n = q.size();
    // Padding queries (the zero vector) are computed and dropped.
    const size_t padded = (n + 15) / 16 * 16;
    q.x.resize(padded, 0.0f), q.y.resize(padded, 0.0f), q.z.resize(padded, 0.0f);
    best.assign(padded, -1.0f);  // the reference's start value
    max_dot(q.x.data(), q.y.data(), q.z.data(), padded, b.x.data(), b.y.data(), b.z.data(), b.size(), best.data());
    for (size_t k = 0; k < n; ++k) {
      const float angle = std::max(0.0f, gpu::sgb_ssdf_angle(best[k]) - half_spacing_);
      out[texel_of[c][k]] = c ? angle : -angle;
    }
  }
  return stats;
}

std::vector<float> ssdf_from_mask(std::span<const uint8_t> mask, uint32_t resolution) {
  std::vector<float> out(size_t(resolution) * resolution);
  BoundarySsdf(resolution).compute(mask, out);
  return out;
}

BoundarySsdf::Stats ssdf_from_maps(std::span<const float> maps, uint32_t count, uint32_t r, uint32_t rv,
                                   std::span<float> out, uint32_t threads) {
  check_visibility_resolution(r, rv);
  const size_t texels = size_t(r) * r, vtexels = size_t(rv) * rv;
  if (maps.size() != texels * count || out.size() != vtexels * count)
    throw Error(fmt::format("ssdf: {} rows need {} map values ({}x{} each) and {} outputs ({}x{} each), got {} and {}",
                            count, texels * count, r, r, vtexels * count, rv, rv, maps.size(), out.size()));
  const BoundarySsdf ssdf(rv);
  if (threads == 0) threads = std::max(1u, std::thread::hardware_concurrency());
  threads = std::max(1u, std::min(threads, count));
  std::atomic<uint32_t> next{0};
  std::vector<BoundarySsdf::Stats> partial(threads);
  std::vector<std::thread> pool;
  for (uint32_t t = 0; t < threads; ++t)
    pool.emplace_back([&, t] {
      for (uint32_t v; (v = next.fetch_add(1)) < count;) {
        const std::vector<uint8_t> mask = visibility_mask(maps.subspan(v * texels, texels), r, rv);
        const BoundarySsdf::Stats s = ssdf.compute(mask, out.subspan(v * vtexels, vtexels));
        partial[t].visible += s.visible;
        partial[t].boundary += s.boundary;
      }
    });
  for (std::thread& t : pool) t.join();
  BoundarySsdf::Stats total;
  for (const BoundarySsdf::Stats& s : partial) total.visible += s.visible, total.boundary += s.boundary;
  return total;
}

}  // namespace sgb::bake
