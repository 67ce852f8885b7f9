#pragma once
// The environment map as a light for the reference tracer, from its real texels.
//
// Radiance is looked up exactly as the renderer does (shaders/lib/environment.glsl): rotation
// about +Y, the METHOD.md section 5 equirectangular convention, bilinear filtering wrapping in u
// and clamping in v, times the intensity. Sampling is a piecewise-constant 2D distribution over the
// texels, drawn with two levels of alias tables (row, then texel: constant time; binary searches
// through 4 MiB of CDFs cost 10% of a direct render), each texel weighted by
// sin(theta) at its row centre and by the luminance of the bilinear radiance integrated over its area
// (a 3x3 tent of its neighbours: 9/16 centre, 3/32 edges, 1/64 corners). Because that integral
// is positive wherever the filtered radiance is, the distribution covers every direction that
// carries light, so light sampling alone is unbiased too (the MIS tests rely on it).
#include <cstdint>
#include <vector>

#include <glm/glm.hpp>

#include "image/image.h"

namespace sgb::reference {

class EnvironmentLight {
 public:
  // `radiance`: 3-channel linear RGB, row 0 at the zenith. Throws sgb::Error when it is empty.
  EnvironmentLight(const ImageF& radiance, double rotation_deg, double intensity);

  glm::dvec3 eval(const glm::dvec3& world_dir) const;
  // Both at once (one direction-to-texel conversion): what an escaping BRDF sample needs.
  glm::dvec3 eval(const glm::dvec3& world_dir, double& pdf) const;

  struct Sample {
    glm::dvec3 wi{0.0};
    glm::dvec3 radiance{0.0};
    double pdf = 0.0;  // solid angle; 0 when the map is black
  };
  // u1 picks the texel, u2 and u3 the point inside it.
  Sample sample(double u1, double u2, double u3) const;
  double pdf(const glm::dvec3& world_dir) const;

  bool has_energy() const { return total_weight_ > 0.0; }
  uint32_t width() const { return width_; }
  uint32_t height() const { return height_; }

 private:
  glm::dvec3 to_map(const glm::dvec3& world_dir) const;
  glm::dvec3 from_map(const glm::dvec3& map_dir) const;
  glm::dvec3 texel(int64_t x, int64_t y) const;
  glm::dvec3 eval_uv(double u, double v) const;
  double pdf_uv(double u, double v) const;
  struct AliasEntry;
  static void build_alias(const double* weights, size_t n, const double* pdfs, AliasEntry* out);

  uint32_t width_ = 0, height_ = 0;
  double cos_a_ = 1.0, sin_a_ = 0.0, intensity_ = 1.0;
  std::vector<float> texels_;
  std::vector<double> pdf_uv_;  // per texel: the density in (u, v) (sin theta included)
  // Two-level alias tables (Walker 1977, Vose 1991): a row by its total weight, then a texel of
  // the row. A single table over all texels is drawn uniformly by index, so every sample missed
  // the cache (24 bytes out of 12 MiB); two levels follow the energy instead: the sun's rows stay
  // cached. Texel entries carry the pdfs, so one entry is all a sample reads.
  struct AliasEntry {
    double pdf_self;   // texel tables: pdf_uv_ of this texel and of its alias
    double pdf_alias;
    float keep;        // probability of keeping this entry rather than taking the alias
    uint32_t alias;
  };
  std::vector<AliasEntry> row_alias_;    // height entries
  std::vector<AliasEntry> texel_alias_;  // height rows of width entries
  double total_weight_ = 0.0;
};

}  // namespace sgb::reference
