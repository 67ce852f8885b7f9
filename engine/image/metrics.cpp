#include "image/metrics.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.h"

namespace sgb {
namespace {

std::string describe(const ImageF& image) {
  return fmt::format("{}x{} with {} channel(s)", image.width, image.height, image.channels);
}

void check_consistent(const ImageF& image, const char* role) {
  if (image.texels.size() != size_t(image.width) * image.height * image.channels) {
    throw Error(fmt::format("compare_images: the {} image says {} but holds {} texel values; expected width * "
                            "height * channels",
                            role, describe(image), image.texels.size()));
  }
}

struct Accumulator {
  double squared = 0.0;
  double rel_squared = 0.0;
  double rel = 0.0;
  double max_abs = 0.0;
  uint64_t count = 0;
  bool non_finite = false;

  void add(double x, double y) {
    ++count;
    if (!std::isfinite(x)) {
      non_finite = true;
      return;
    }
    const double d = x - y;
    squared += d * d;
    rel_squared += d * d / (y * y + kRelMseEpsilon);
    rel += std::fabs(d) / (std::fabs(y) + kRelMseEpsilon);
    max_abs = std::max(max_abs, std::fabs(d));
  }

  ChannelMetrics result() const {
    if (non_finite) {
      constexpr double inf = std::numeric_limits<double>::infinity();
      return {inf, inf, inf, inf};
    }
    const double n = double(count);
    return {std::sqrt(squared / n), rel_squared / n, rel / n, max_abs};
  }
};

}  // namespace

ImageMetrics compare_images(const ImageF& test, const ImageF& reference, const ImageF* mask) {
  check_consistent(test, "test");
  check_consistent(reference, "reference");
  if (test.width != reference.width || test.height != reference.height || test.channels != reference.channels) {
    throw Error(fmt::format("compare_images: the test image is {} but the reference is {}; they must have the same "
                            "size and channel count",
                            describe(test), describe(reference)));
  }
  if (mask) {
    check_consistent(*mask, "mask");
    if (mask->width != test.width || mask->height != test.height || mask->channels != 1) {
      throw Error(fmt::format("compare_images: the mask is {} but the images are {}; expected a 1-channel mask of "
                              "the same size",
                              describe(*mask), describe(test)));
    }
  }
  const auto reference_bad =
      std::count_if(reference.texels.begin(), reference.texels.end(), [](float v) { return !std::isfinite(v); });
  if (reference_bad > 0) {
    throw Error(fmt::format("compare_images: the reference image ({}) has {} NaN or Inf texel values; a reference "
                            "must be finite",
                            describe(reference), reference_bad));
  }

  const uint32_t channels = test.channels;
  std::vector<Accumulator> per_channel(channels);
  Accumulator total;
  ImageMetrics metrics;
  const size_t pixels = size_t(test.width) * test.height;
  for (size_t p = 0; p < pixels; ++p) {
    if (mask && !(mask->texels[p] > 0.5f)) continue;
    ++metrics.pixels;
    for (uint32_t c = 0; c < channels; ++c) {
      const double x = test.texels[p * channels + c];
      const double y = reference.texels[p * channels + c];
      if (!std::isfinite(x)) ++metrics.non_finite;
      per_channel[c].add(x, y);
      total.add(x, y);
    }
  }
  if (metrics.pixels == 0) {
    // An empty comparison would pass any threshold: almost surely a bug in the caller.
    throw Error(fmt::format("compare_images: no pixel to compare (images {}, {}); expected at least one pixel "
                            "inside the mask",
                            describe(test), mask ? "the mask excludes every pixel" : "the images are empty"));
  }
  for (const Accumulator& a : per_channel) metrics.channels.push_back(a.result());
  metrics.total = total.result();
  return metrics;
}

}  // namespace sgb
