#pragma once
// Error metrics on linear HDR images (METHOD.md section 5). `test` and `reference` must have the
// same size and channel count (sgb::Error otherwise). An optional mask (1 channel, same size,
// texel > 0.5 = included) restricts every metric. A non-finite `test` texel makes every metric of its
// channel and of the total infinite (so no threshold passes); a non-finite `reference` texel, or a
// comparison with no included pixel, throws sgb::Error.
#include <vector>

#include "image/image.h"

namespace sgb {

struct ChannelMetrics {
  double rmse = 0.0;
  double rel_mse = 0.0;        // mean((x - y)^2 / (y^2 + epsilon)), epsilon = 0.01
  double mean_rel_error = 0.0; // mean(|x - y| / (|y| + epsilon))
  double max_abs = 0.0;
};

struct ImageMetrics {
  std::vector<ChannelMetrics> channels;
  ChannelMetrics total;   // over all channels of all included pixels
  uint64_t pixels = 0;    // included pixels
  uint64_t non_finite = 0; // texels of `test` that are NaN or Inf (they count as errors: max_abs = inf)
};

constexpr double kRelMseEpsilon = 0.01;

ImageMetrics compare_images(const ImageF& test, const ImageF& reference, const ImageF* mask = nullptr);

}  // namespace sgb
