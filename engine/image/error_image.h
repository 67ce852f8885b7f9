#pragma once
// False-colour error images for people: where and how much a test image differs from a reference.
// Per pixel, the error is a metric averaged over the chosen channels:
//   relative  |x - y| / (|y| + 0.01)        (the default; the epsilon of metrics.h)
//   absolute  |x - y|
//   signed    (x - y) / (|y| + 0.01)        (a diverging map: blue where test < reference, red where >)
// The error's magnitude is mapped on a log10 scale from `lower` (the ramp's bottom: black) to `upper`
// (its top: white for the sequential ramp, light blue / light red for the diverging one); errors
// below `lower`, zero included, get the bottom colour and errors above `upper` the top one.
// Pixels outside the mask are mid grey, pixels with a NaN or Inf test texel in a chosen channel are
// magenta. Below the image, after a 2-row grey gap, a 12-row colour bar shows the ramp from left to
// right: lower .. upper, or for `signed` -upper .. -lower | lower .. upper (black in the middle).
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "image/image.h"

namespace sgb {

enum class ErrorMetric { Relative, Absolute, Signed };

// "relative", "absolute", "signed"; parse_error_metric throws sgb::InputError for anything else.
std::string_view error_metric_name(ErrorMetric metric);
ErrorMetric parse_error_metric(std::string_view name);

struct ErrorImageOptions {
  ErrorMetric metric = ErrorMetric::Relative;
  std::vector<uint32_t> channels;  // channel indices averaged per pixel; empty = all channels
  // The log scale's bounds, 0 < lower < upper. Default: 1e-3 .. 1 for relative and signed; for
  // absolute, the 99th percentile p of the included finite pixels' errors gives p / 1000 .. p
  // (p = 0 falls back to the largest error, and an image without any error to 1e-3 .. 1).
  std::optional<double> lower;
  std::optional<double> upper;
};

// The scale that was used, for the caption next to the image.
struct ErrorScale {
  ErrorMetric metric = ErrorMetric::Relative;
  double lower = 0.0;
  double upper = 0.0;
  bool automatic = false;  // derived from the data (absolute without bounds given)

  // e.g. "1e-03 (black) .. 1 (white), log10 of |x-y|/(|y|+0.01), averaged over the channels".
  std::string describe() const;
};

constexpr uint32_t kErrorBarGapRows = 2;  // grey rows between the image and the colour bar
constexpr uint32_t kErrorBarRows = 12;    // the colour bar itself

struct ErrorImage {
  uint32_t width = 0;   // the images' width
  uint32_t height = 0;  // the images' height + kErrorBarGapRows + kErrorBarRows
  std::vector<uint8_t> rgb8;  // width * height * 3, display-encoded (sRGB) bytes, row 0 at the top
  ErrorScale scale;

  const uint8_t* pixel(uint32_t x, uint32_t y) const { return &rgb8[(size_t(y) * width + x) * 3]; }
};

// The colours, exposed for tests and captions. t in [0, 1] (clamped).
struct Rgb8 {
  uint8_t r = 0, g = 0, b = 0;
  bool operator==(const Rgb8&) const = default;
};
Rgb8 sequential_ramp(double t);                   // black -> dark blue -> purple -> orange -> yellow -> white
Rgb8 diverging_ramp(double t, bool positive);     // black -> saturated red (positive) or blue (negative)
constexpr Rgb8 kMaskedOutColour{128, 128, 128};
constexpr Rgb8 kNonFiniteColour{255, 0, 255};

// Throws sgb::Error (nothing is written) when the sizes or channel counts differ, the mask is not
// 1 channel of the same size, a channel index is out of range, the reference has a non-finite texel
// in a chosen channel, or the bounds are not 0 < lower < upper (both finite).
ErrorImage make_error_image(const ImageF& test, const ImageF& reference, const ImageF* mask = nullptr,
                            const ErrorImageOptions& options = {});

// Writes an ErrorImage as an RGB PNG, atomically (temporary file in the same folder, then rename).
void write_error_image(const std::string& path, const ErrorImage& image);

}  // namespace sgb
