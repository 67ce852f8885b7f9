#include "image/error_image.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <limits>

#include "core/error.h"
#include "image/metrics.h"
#include "image/png_srgb8.h"

namespace sgb {
namespace {

namespace fs = std::filesystem;

struct RampStop {
  double t;
  Rgb8 colour;
};

// The sequential ramp, in display-encoded bytes. Lightness rises monotonically (roughly 0, 8, 25, 55,
// 85, 100 % luminance), so the ramp still reads as "more error" in grey scale and for most colour-vision
// deficiencies; the hue changes keep neighbouring decades apart.
constexpr std::array<RampStop, 6> kSequential{{
    {0.00, {0, 0, 0}},        // black: no error (or below the lower bound)
    {0.18, {22, 20, 96}},     // dark blue
    {0.40, {122, 32, 140}},   // purple
    {0.65, {234, 108, 32}},   // orange
    {0.85, {250, 214, 44}},   // yellow
    {1.00, {255, 255, 255}},  // white: the upper bound and beyond
}};

// The diverging ramp's two arms: both start black (small error) and end light but saturated, so
// that the sign stays visible even at the upper bound.
constexpr std::array<RampStop, 4> kPositive{{
    {0.00, {0, 0, 0}},
    {0.35, {112, 12, 10}},
    {0.70, {222, 52, 30}},
    {1.00, {255, 172, 142}},
}};
constexpr std::array<RampStop, 4> kNegative{{
    {0.00, {0, 0, 0}},
    {0.35, {10, 26, 116}},
    {0.70, {40, 102, 226}},
    {1.00, {152, 202, 255}},
}};

template <size_t N>
Rgb8 interpolate(const std::array<RampStop, N>& stops, double t) {
  t = std::isfinite(t) ? std::clamp(t, 0.0, 1.0) : 0.0;
  size_t i = 0;
  while (i + 2 < N && t > stops[i + 1].t) ++i;
  const RampStop& a = stops[i];
  const RampStop& b = stops[i + 1];
  const double f = (t - a.t) / (b.t - a.t);
  const auto mix = [f](uint8_t u, uint8_t v) { return uint8_t(std::lround(u + f * (double(v) - double(u)))); };
  return {mix(a.colour.r, b.colour.r), mix(a.colour.g, b.colour.g), mix(a.colour.b, b.colour.b)};
}

std::string describe(const ImageF& image) {
  return fmt::format("{}x{} with {} channel(s)", image.width, image.height, image.channels);
}

void check_inputs(const ImageF& test, const ImageF& reference, const ImageF* mask,
                  const std::vector<uint32_t>& channels) {
  for (const auto& [image, role] : {std::pair{&test, "test"}, std::pair{&reference, "reference"}}) {
    if (image->width == 0 || image->height == 0 || image->channels == 0) {
      throw Error(fmt::format("error image: the {} image is {}; expected at least 1x1 with 1 channel", role,
                              describe(*image)));
    }
    if (image->texels.size() != size_t(image->width) * image->height * image->channels) {
      throw Error(fmt::format("error image: the {} image says {} but holds {} texel values; expected width * "
                              "height * channels",
                              role, describe(*image), image->texels.size()));
    }
  }
  if (test.width != reference.width || test.height != reference.height || test.channels != reference.channels) {
    throw Error(fmt::format("error image: the test image is {} but the reference is {}; they must have the same "
                            "size and channel count",
                            describe(test), describe(reference)));
  }
  if (mask && (mask->width != test.width || mask->height != test.height || mask->channels != 1 ||
               mask->texels.size() != size_t(test.width) * test.height)) {
    throw Error(fmt::format("error image: the mask is {} but the images are {}; expected a 1-channel mask of the "
                            "same size",
                            describe(*mask), describe(test)));
  }
  for (uint32_t c : channels) {
    if (c >= test.channels) {
      throw Error(fmt::format("error image: channel index {} is out of range for images with {} channel(s)", c,
                              test.channels));
    }
  }
  for (size_t p = 0; p < size_t(reference.width) * reference.height; ++p) {
    for (uint32_t c : channels) {
      if (!std::isfinite(reference.texels[p * reference.channels + c])) {
        throw Error(fmt::format("error image: the reference has a NaN or Inf texel at pixel ({}, {}), channel {}; "
                                "a reference must be finite",
                                p % reference.width, p / reference.width, c));
      }
    }
  }
}

// A per-pixel error; NaN marks a non-finite test texel.
double pixel_error(const ImageF& test, const ImageF& reference, size_t pixel, const std::vector<uint32_t>& channels,
                   ErrorMetric metric) {
  double sum = 0.0;
  for (uint32_t c : channels) {
    const double x = test.texels[pixel * test.channels + c];
    const double y = reference.texels[pixel * reference.channels + c];
    if (!std::isfinite(x)) return std::numeric_limits<double>::quiet_NaN();
    switch (metric) {
      case ErrorMetric::Relative: sum += std::fabs(x - y) / (std::fabs(y) + kRelMseEpsilon); break;
      case ErrorMetric::Absolute: sum += std::fabs(x - y); break;
      case ErrorMetric::Signed: sum += (x - y) / (std::fabs(y) + kRelMseEpsilon); break;
    }
  }
  return sum / double(channels.size());
}

// Nearest-rank percentile of the finite values (0 when there are none).
double percentile(std::vector<double> values, double fraction) {
  if (values.empty()) return 0.0;
  // The small slack keeps 0.99 * 200 (not exactly 198 in binary) from rounding up to rank 199.
  const size_t rank = std::clamp<size_t>(size_t(std::ceil(fraction * double(values.size()) - 1e-9)), 1, values.size());
  std::nth_element(values.begin(), values.begin() + ptrdiff_t(rank - 1), values.end());
  return values[rank - 1];
}

ErrorScale choose_scale(const ErrorImageOptions& options, const std::vector<double>& errors) {
  ErrorScale scale;
  scale.metric = options.metric;
  if (options.lower.has_value() != options.upper.has_value()) {
    throw Error("error image: give both bounds of the colour scale (lower and upper) or neither");
  }
  if (options.lower) {
    scale.lower = *options.lower;
    scale.upper = *options.upper;
    if (!(std::isfinite(scale.lower) && std::isfinite(scale.upper) && scale.lower > 0.0 && scale.lower < scale.upper)) {
      throw Error(fmt::format("error image: colour scale {} .. {} is not valid; the scale is logarithmic, so it "
                              "needs 0 < lower < upper (e.g. 1e-3 .. 1)",
                              scale.lower, scale.upper));
    }
    return scale;
  }
  if (options.metric != ErrorMetric::Absolute) {
    scale.lower = 1e-3;
    scale.upper = 1.0;
    return scale;
  }
  // Absolute errors have the image's units, so the scale comes from the data: the 99th percentile
  // keeps a few fireflies from squashing everything else into black.
  std::vector<double> finite;
  finite.reserve(errors.size());
  for (double e : errors)
    if (std::isfinite(e)) finite.push_back(e);
  double upper = percentile(finite, 0.99);
  if (upper <= 0.0 && !finite.empty()) upper = *std::max_element(finite.begin(), finite.end());
  if (!(upper > 0.0)) upper = 1.0;  // no error at all: any scale shows black
  scale.upper = upper;
  scale.lower = upper / 1000.0;
  scale.automatic = true;
  return scale;
}

// Position of |error| on the log scale: 0 at or below lower, 1 at or above upper.
double log_position(double magnitude, const ErrorScale& scale) {
  if (!(magnitude > scale.lower)) return 0.0;
  const double t = (std::log10(magnitude) - std::log10(scale.lower)) / (std::log10(scale.upper) - std::log10(scale.lower));
  return std::clamp(t, 0.0, 1.0);
}

// "0.001", "1", "2.5e-05": short, and exact for the defaults.
std::string format_bound(double v) { return fmt::format("{:.3g}", v); }

}  // namespace

std::string_view error_metric_name(ErrorMetric metric) {
  switch (metric) {
    case ErrorMetric::Relative: return "relative";
    case ErrorMetric::Absolute: return "absolute";
    case ErrorMetric::Signed: return "signed";
  }
  return "?";
}

ErrorMetric parse_error_metric(std::string_view name) {
  for (ErrorMetric m : {ErrorMetric::Relative, ErrorMetric::Absolute, ErrorMetric::Signed})
    if (name == error_metric_name(m)) return m;
  throw InputError(fmt::format("error metric '{}' is unknown; expected relative, absolute or signed", name));
}

std::string ErrorScale::describe() const {
  const std::string how = automatic ? ", from the 99th percentile" : "";
  switch (metric) {
    case ErrorMetric::Relative:
      return fmt::format("{} (black) .. {} (white), log10 of |x-y|/(|y|+0.01) averaged over the channels{}",
                         format_bound(lower), format_bound(upper), how);
    case ErrorMetric::Absolute:
      return fmt::format("{} (black) .. {} (white), log10 of |x-y| averaged over the channels{}", format_bound(lower),
                         format_bound(upper), how);
    case ErrorMetric::Signed:
      return fmt::format("-{0} (light blue) .. -{1} | {1} (black) .. {0} (light red), log10 of |(x-y)/(|y|+0.01)| "
                         "averaged over the channels; blue: test < reference, red: test > reference",
                         format_bound(upper), format_bound(lower));
  }
  return {};
}

Rgb8 sequential_ramp(double t) { return interpolate(kSequential, t); }

Rgb8 diverging_ramp(double t, bool positive) { return positive ? interpolate(kPositive, t) : interpolate(kNegative, t); }

ErrorImage make_error_image(const ImageF& test, const ImageF& reference, const ImageF* mask,
                            const ErrorImageOptions& options) {
  std::vector<uint32_t> channels = options.channels;
  if (channels.empty()) {
    for (uint32_t c = 0; c < test.channels; ++c) channels.push_back(c);
  }
  check_inputs(test, reference, mask, channels);

  // 1. Per-pixel errors (NaN: a non-finite test texel; masked-out pixels are left out of the scale).
  const size_t pixels = size_t(test.width) * test.height;
  const auto included = [&](size_t p) { return !mask || mask->texels[p] > 0.5f; };
  std::vector<double> errors(pixels, 0.0);
  std::vector<double> included_errors;
  included_errors.reserve(pixels);
  for (size_t p = 0; p < pixels; ++p) {
    if (!included(p)) continue;
    errors[p] = pixel_error(test, reference, p, channels, options.metric);
    included_errors.push_back(errors[p]);
  }

  // 2. The scale (validated before anything else is built).
  ErrorImage out;
  out.scale = choose_scale(options, included_errors);
  out.width = test.width;
  out.height = test.height + kErrorBarGapRows + kErrorBarRows;
  out.rgb8.resize(size_t(out.width) * out.height * 3);
  const auto put = [&out](uint32_t x, uint32_t y, Rgb8 c) {
    uint8_t* px = &out.rgb8[(size_t(y) * out.width + x) * 3];
    px[0] = c.r;
    px[1] = c.g;
    px[2] = c.b;
  };

  // 3. The image.
  const bool diverging = options.metric == ErrorMetric::Signed;
  for (size_t p = 0; p < pixels; ++p) {
    const uint32_t x = uint32_t(p % test.width), y = uint32_t(p / test.width);
    Rgb8 colour;
    if (!included(p)) {
      colour = kMaskedOutColour;
    } else if (std::isnan(errors[p])) {
      colour = kNonFiniteColour;
    } else {
      const double t = log_position(std::fabs(errors[p]), out.scale);
      colour = diverging ? diverging_ramp(t, errors[p] > 0.0) : sequential_ramp(t);
    }
    put(x, y, colour);
  }

  // 4. The gap and the colour bar: sampled at pixel centres, so both ends are within half a pixel of
  // the bounds.
  for (uint32_t y = test.height; y < test.height + kErrorBarGapRows; ++y)
    for (uint32_t x = 0; x < out.width; ++x) put(x, y, kMaskedOutColour);
  for (uint32_t x = 0; x < out.width; ++x) {
    const double u = (double(x) + 0.5) / double(out.width);
    const Rgb8 colour = !diverging ? sequential_ramp(u)
                        : u < 0.5  ? diverging_ramp(1.0 - 2.0 * u, false)
                                   : diverging_ramp(2.0 * u - 1.0, true);
    for (uint32_t y = test.height + kErrorBarGapRows; y < out.height; ++y) put(x, y, colour);
  }
  return out;
}

void write_error_image(const std::string& path, const ErrorImage& image) {
  if (image.width == 0 || image.height == 0 || image.rgb8.size() != size_t(image.width) * image.height * 3) {
    throw Error(fmt::format("cannot write error image '{}': it says {}x{} but holds {} bytes; expected width * "
                            "height * 3 (build it with make_error_image)",
                            path, image.width, image.height, image.rgb8.size()));
  }
  const fs::path parent = fs::path(path).parent_path();
  std::error_code ec;
  if (!parent.empty() && !fs::is_directory(parent, ec)) {
    throw Error(fmt::format("cannot write error image '{}': the folder '{}' does not exist; create it first", path,
                            parent.string()));
  }
  // write_png_srgb8 takes RGBA (the GPU's layout) and drops the alpha again.
  std::vector<uint8_t> rgba(size_t(image.width) * image.height * 4, 255);
  for (size_t p = 0; p < size_t(image.width) * image.height; ++p)
    for (size_t c = 0; c < 3; ++c) rgba[p * 4 + c] = image.rgb8[p * 3 + c];
  write_png_srgb8(path, image.width, image.height, rgba);
}

}  // namespace sgb
