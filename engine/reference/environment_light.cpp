#include "reference/environment_light.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/error.h"
#include "image/environment_map.h"

namespace sgb::reference {
namespace {

constexpr double kPi = std::numbers::pi;

double luminance(const glm::dvec3& c) { return 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z; }

}  // namespace

EnvironmentLight::EnvironmentLight(const ImageF& radiance, double rotation_deg, double intensity)
    : width_(radiance.width), height_(radiance.height), intensity_(intensity) {
  if (radiance.width == 0 || radiance.height == 0 || radiance.channels != 3 ||
      radiance.texels.size() != size_t(radiance.width) * radiance.height * 3)
    throw Error(fmt::format("environment light: expected a non-empty 3-channel map, got {}x{} with {} channel(s)",
                            radiance.width, radiance.height, radiance.channels));
  // The same float rotation the renderer uses (environment_lookup()).
  const float a = float(rotation_deg) * float(std::numbers::pi / 180.0);
  cos_a_ = double(std::cos(a));
  sin_a_ = double(std::sin(a));
  // Renormalised in double: float's cos^2 + sin^2 is 1 only to 6e-8, enough to tilt a direction's
  // round trip through the rotation by 1e-8 and move a sample off the steep edge of the sun.
  const double r = std::hypot(cos_a_, sin_a_);
  cos_a_ /= r;
  sin_a_ /= r;
  texels_ = radiance.texels;

  const size_t w = width_, h = height_;
  std::vector<double> weights(w * h, 0.0);
  for (size_t y = 0; y < h; ++y) {
    const double sin_theta = std::sin(kPi * (double(y) + 0.5) / double(h));
    for (size_t x = 0; x < w; ++x) {
      double filtered = 0.0;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const double wy = dy == 0 ? 0.75 : 0.125;
          const double wx = dx == 0 ? 0.75 : 0.125;
          filtered += wx * wy * std::max(0.0, luminance(texel(int64_t(x) + dx, int64_t(y) + dy)));
        }
      weights[y * w + x] = filtered * sin_theta;
      total_weight_ += weights[y * w + x];
    }
  }
  if (!(total_weight_ > 0.0)) return;
  const size_t n = w * h;
  pdf_uv_.resize(n);
  for (size_t i = 0; i < n; ++i) pdf_uv_[i] = weights[i] / total_weight_ * double(n);
  std::vector<double> row_weights(h, 0.0);
  for (size_t y = 0; y < h; ++y)
    for (size_t x = 0; x < w; ++x) row_weights[y] += weights[y * w + x];
  row_alias_.resize(h);
  build_alias(row_weights.data(), h, nullptr, row_alias_.data());
  texel_alias_.resize(n);
  for (size_t y = 0; y < h; ++y)
    if (row_weights[y] > 0.0) build_alias(&weights[y * w], w, &pdf_uv_[y * w], &texel_alias_[y * w]);
}

void EnvironmentLight::build_alias(const double* weights, size_t n, const double* pdfs, AliasEntry* out) {
  // Vose's method: scaled probabilities n p_i, split into small (< 1) and large (>= 1); each small
  // entry is topped up by a large one.
  double total = 0.0;
  for (size_t i = 0; i < n; ++i) total += weights[i];
  std::vector<double> scaled(n);
  std::vector<uint32_t> small, large;
  for (size_t i = 0; i < n; ++i) {
    scaled[i] = weights[i] / total * double(n);
    (scaled[i] < 1.0 ? small : large).push_back(uint32_t(i));
  }
  const auto pdf = [&](size_t i) { return pdfs ? pdfs[i] : 0.0; };
  while (!small.empty() && !large.empty()) {
    const uint32_t s_i = small.back(), l_i = large.back();
    small.pop_back();
    out[s_i] = AliasEntry{pdf(s_i), pdf(l_i), float(scaled[s_i]), l_i};
    scaled[l_i] -= 1.0 - scaled[s_i];
    if (scaled[l_i] < 1.0) {
      large.pop_back();
      small.push_back(l_i);
    }
  }
  // What is left is 1 up to rounding, except that rounding can strand an empty entry here: it
  // must never be drawn, so it defers to the heaviest one.
  const size_t heaviest = size_t(std::max_element(weights, weights + n) - weights);
  for (uint32_t i : large) out[i] = AliasEntry{pdf(i), pdf(i), 1.0f, i};
  for (uint32_t i : small)
    out[i] = weights[i] > 0.0 ? AliasEntry{pdf(i), pdf(i), 1.0f, i}
                              : AliasEntry{pdf(i), pdf(heaviest), 0.0f, uint32_t(heaviest)};
}

glm::dvec3 EnvironmentLight::texel(int64_t x, int64_t y) const {
  const int64_t w = width_, h = height_;
  // x is at most one map width outside [0, w) (bilinear taps and the 3x3 tent).
  x = x < 0 ? x + w : (x >= w ? x - w : x);
  y = std::clamp<int64_t>(y, 0, h - 1);
  const float* t = &texels_[3 * size_t(y * w + x)];
  return glm::dvec3(t[0], t[1], t[2]);
}

glm::dvec3 EnvironmentLight::to_map(const glm::dvec3& d) const {
  return glm::dvec3(cos_a_ * d.x - sin_a_ * d.z, d.y, sin_a_ * d.x + cos_a_ * d.z);
}

glm::dvec3 EnvironmentLight::from_map(const glm::dvec3& d) const {
  return glm::dvec3(cos_a_ * d.x + sin_a_ * d.z, d.y, -sin_a_ * d.x + cos_a_ * d.z);
}

glm::dvec3 EnvironmentLight::eval_uv(double u, double v) const {
  const double px = u * width_ - 0.5, py = v * height_ - 0.5;
  const double fx = std::floor(px), fy = std::floor(py);
  const double wx = px - fx, wy = py - fy;
  const int64_t x0 = int64_t(fx), y0 = int64_t(fy);
  const glm::dvec3 top = glm::mix(texel(x0, y0), texel(x0 + 1, y0), wx);
  const glm::dvec3 bottom = glm::mix(texel(x0, y0 + 1), texel(x0 + 1, y0 + 1), wx);
  return glm::mix(top, bottom, wy) * intensity_;
}

double EnvironmentLight::pdf_uv(double u, double v) const {
  if (!has_energy()) return 0.0;
  const size_t x = std::min<size_t>(size_t(u * width_), width_ - 1);
  const size_t y = std::min<size_t>(size_t(v * height_), height_ - 1);
  const double sin_theta = std::sin(kPi * v);
  if (!(sin_theta > 0.0)) return 0.0;
  return pdf_uv_[y * width_ + x] / (2.0 * kPi * kPi * sin_theta);
}

glm::dvec3 EnvironmentLight::eval(const glm::dvec3& world_dir) const {
  const glm::dvec3 d = to_map(world_dir);
  const EquirectUV uv = direction_to_equirect(d.x, d.y, d.z);
  return eval_uv(uv.u, uv.v);
}

glm::dvec3 EnvironmentLight::eval(const glm::dvec3& world_dir, double& pdf) const {
  const glm::dvec3 d = to_map(world_dir);
  const EquirectUV uv = direction_to_equirect(d.x, d.y, d.z);
  pdf = pdf_uv(uv.u, uv.v);
  return eval_uv(uv.u, uv.v);
}

EnvironmentLight::Sample EnvironmentLight::sample(double u1, double u2, double u3) const {
  Sample s;
  if (!has_energy()) return s;
  // u1 picks the row and, from its remaining bits, the texel: 53 bits leave ~34 for the texel.
  const auto pick = [](const AliasEntry* table, size_t n, double& u) {
    const double scaled = u * double(n);
    const size_t i = std::min(size_t(scaled), n - 1);
    const double coin = scaled - double(i);
    const bool keep = coin < double(table[i].keep);
    u = keep ? coin / double(table[i].keep) : (coin - double(table[i].keep)) / (1.0 - double(table[i].keep));
    u = std::clamp(u, 0.0, std::nextafter(1.0, 0.0));
    return keep ? i : size_t(table[i].alias);
  };
  double u = u1;
  const size_t y = pick(row_alias_.data(), height_, u);
  const AliasEntry* row = &texel_alias_[y * width_];
  const double scaled = u * double(width_);
  size_t x = std::min(size_t(scaled), size_t(width_) - 1);
  double pdf_uv = row[x].pdf_self;
  if (scaled - double(x) >= double(row[x].keep)) {
    pdf_uv = row[x].pdf_alias;
    x = row[x].alias;
  }
  const double uu = (double(x) + u2) / double(width_);
  const double v = (double(y) + u3) / double(height_);
  const double sin_theta = std::sin(kPi * v);
  if (!(sin_theta > 0.0) || !(pdf_uv > 0.0)) return Sample{};
  glm::dvec3 d;
  equirect_to_direction(uu, v, d.x, d.y, d.z);
  s.wi = glm::normalize(from_map(d));
  s.pdf = pdf_uv / (2.0 * kPi * kPi * sin_theta);
  // The radiance at the sampled (u, v) itself: the round trip through atan2 would only add rounding.
  s.radiance = eval_uv(uu, v);
  return s;
}

double EnvironmentLight::pdf(const glm::dvec3& world_dir) const {
  const glm::dvec3 d = to_map(world_dir);
  const EquirectUV uv = direction_to_equirect(d.x, d.y, d.z);
  return pdf_uv(uv.u, uv.v);
}

}  // namespace sgb::reference
