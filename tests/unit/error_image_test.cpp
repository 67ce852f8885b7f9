// False-colour error images (engine/image/error_image.h): where on the ramp a known error lands,
// the mask, NaN and colour-bar conventions, the automatic absolute scale, and that bad input throws
// before anything is written. Files go to a fresh folder per test under SGB_TEST_OUTPUT_DIR.
#include <gtest/gtest.h>

#include <OpenImageIO/imageio.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "core/error.h"
#include "image/error_image.h"
#include "support/test_helpers.h"

namespace sgb {
namespace {

using test::thrown_message;
namespace fs = std::filesystem;

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr uint32_t kBarStart = kErrorBarGapRows;  // first colour-bar row below an image of height 0

fs::path test_dir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const fs::path dir = fs::path(SGB_TEST_OUTPUT_DIR) / "error_image_test" /
                       (std::string(info->test_suite_name()) + "." + info->name());
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

ImageF constant(uint32_t w, uint32_t h, uint32_t c, float value) {
  ImageF image(w, h, c);
  std::fill(image.texels.begin(), image.texels.end(), value);
  return image;
}

Rgb8 at(const ErrorImage& image, uint32_t x, uint32_t y) {
  const uint8_t* p = image.pixel(x, y);
  return {p[0], p[1], p[2]};
}

// Within one step per channel: the byte interpolation rounds, and float texels shift t slightly.
void expect_near(Rgb8 actual, Rgb8 expected, const std::string& what) {
  EXPECT_NEAR(actual.r, expected.r, 1) << what;
  EXPECT_NEAR(actual.g, expected.g, 1) << what;
  EXPECT_NEAR(actual.b, expected.b, 1) << what;
}

double luminance(Rgb8 c) { return 0.2126 * c.r + 0.7152 * c.g + 0.0722 * c.b; }

TEST(ErrorImage, IdenticalImagesGiveTheLowestColourEverywhere) {
  ImageF image(6, 4, 3);
  for (size_t i = 0; i < image.texels.size(); ++i) image.texels[i] = 0.25f * float(i % 7) - 0.5f;
  for (ErrorMetric metric : {ErrorMetric::Relative, ErrorMetric::Absolute, ErrorMetric::Signed}) {
    ErrorImageOptions options;
    options.metric = metric;
    const ErrorImage e = make_error_image(image, image, nullptr, options);
    ASSERT_EQ(e.width, 6u);
    ASSERT_EQ(e.height, 4u + kErrorBarGapRows + kErrorBarRows);
    for (uint32_t y = 0; y < 4; ++y)
      for (uint32_t x = 0; x < 6; ++x)
        EXPECT_EQ(at(e, x, y), (Rgb8{0, 0, 0})) << error_metric_name(metric) << " at (" << x << ", " << y << ")";
  }
  EXPECT_EQ(sequential_ramp(0.0), (Rgb8{0, 0, 0}));
  EXPECT_EQ(sequential_ramp(1.0), (Rgb8{255, 255, 255}));
  EXPECT_EQ(diverging_ramp(0.0, true), (Rgb8{0, 0, 0}));
  EXPECT_EQ(diverging_ramp(0.0, false), (Rgb8{0, 0, 0}));
}

TEST(ErrorImage, KnownErrorsLandWhereTheLogScaleSays) {
  // Relative errors |x - y| / (|y| + 0.01) against y = 1 on the default 1e-3 .. 1 scale:
  // 10^-1.5 is half way up, 10^-2 one third, 1e-4 below the scale, 5 above it.
  const std::vector<double> errors = {std::pow(10.0, -1.5), 1e-2, 1e-4, 5.0};
  const std::vector<double> expected_t = {0.5, 1.0 / 3.0, 0.0, 1.0};
  const ImageF reference = constant(4, 1, 1, 1.0f);
  ImageF test = reference;
  for (uint32_t x = 0; x < 4; ++x) test.at(x, 0, 0) = float(1.0 + errors[x] * 1.01);
  const ErrorImage e = make_error_image(test, reference);
  EXPECT_EQ(e.scale.lower, 1e-3);
  EXPECT_EQ(e.scale.upper, 1.0);
  EXPECT_FALSE(e.scale.automatic);
  for (uint32_t x = 0; x < 4; ++x)
    expect_near(at(e, x, 0), sequential_ramp(expected_t[x]), "relative error " + std::to_string(errors[x]));

  // The error is averaged over the channels: (0.2 + 0) / 2 = 0.1 on the range 0.01 .. 1 is half way.
  ImageF rgb_reference = constant(1, 1, 2, 0.0f);
  ImageF rgb_test = rgb_reference;
  rgb_test.at(0, 0, 0) = 0.2f;
  ErrorImageOptions absolute;
  absolute.metric = ErrorMetric::Absolute;
  absolute.lower = 0.01;
  absolute.upper = 1.0;
  expect_near(at(make_error_image(rgb_test, rgb_reference, nullptr, absolute), 0, 0), sequential_ramp(0.5),
              "absolute, two channels");
  // Only channel 1 chosen: no error at all.
  absolute.channels = {1};
  EXPECT_EQ(at(make_error_image(rgb_test, rgb_reference, nullptr, absolute), 0, 0), (Rgb8{0, 0, 0}));
}

TEST(ErrorImage, SignedErrorsAreBlueBelowAndRedAboveTheReference) {
  const ImageF reference = constant(2, 1, 3, 1.0f);
  ImageF test = reference;
  for (uint32_t c = 0; c < 3; ++c) {
    test.at(0, 0, c) = 1.0f - 0.0316f * 1.01f;  // relative error -10^-1.5: half way up the blue arm
    test.at(1, 0, c) = 1.0f + 0.0316f * 1.01f;  // +10^-1.5: half way up the red arm
  }
  ErrorImageOptions options;
  options.metric = ErrorMetric::Signed;
  const ErrorImage e = make_error_image(test, reference, nullptr, options);
  const Rgb8 below = at(e, 0, 0), above = at(e, 1, 0);
  expect_near(below, diverging_ramp(0.5, false), "test < reference");
  expect_near(above, diverging_ramp(0.5, true), "test > reference");
  EXPECT_GT(below.b, below.r);
  EXPECT_GT(above.r, above.b);
  EXPECT_CONTAINS(e.scale.describe(), "blue: test < reference");
}

TEST(ErrorImage, MaskedOutPixelsAreGreyAndDoNotSetTheScale) {
  const ImageF reference = constant(3, 1, 1, 0.0f);
  ImageF test = reference;
  test.at(0, 0, 0) = 1.0f;
  test.at(1, 0, 0) = 2.0f;
  test.at(2, 0, 0) = 1000.0f;  // outside the mask: it must not stretch the automatic scale
  ImageF mask(3, 1, 1);
  mask.texels = {1.0f, 0.75f, 0.5f};  // 0.5 is not > 0.5: pixel 2 is out
  ErrorImageOptions options;
  options.metric = ErrorMetric::Absolute;
  const ErrorImage e = make_error_image(test, reference, &mask, options);
  EXPECT_EQ(at(e, 2, 0), kMaskedOutColour);
  EXPECT_TRUE(e.scale.automatic);
  EXPECT_DOUBLE_EQ(e.scale.upper, 2.0);  // the 99th percentile (nearest rank) of {1, 2}
  EXPECT_DOUBLE_EQ(e.scale.lower, 0.002);
  EXPECT_EQ(at(e, 1, 0), (Rgb8{255, 255, 255}));
  expect_near(at(e, 0, 0), sequential_ramp((3.0 - std::log10(2.0)) / 3.0), "1 on the scale 0.002 .. 2");
}

TEST(ErrorImage, AutomaticAbsoluteScaleUsesThe99thPercentile) {
  // 200 pixels with errors 1, 2, ..., 200: the nearest-rank 99th percentile is 198.
  const ImageF reference = constant(200, 1, 1, 0.0f);
  ImageF test = reference;
  for (uint32_t x = 0; x < 200; ++x) test.at(x, 0, 0) = float(x + 1);
  ErrorImageOptions options;
  options.metric = ErrorMetric::Absolute;
  ErrorImage e = make_error_image(test, reference, nullptr, options);
  EXPECT_DOUBLE_EQ(e.scale.upper, 198.0);
  EXPECT_DOUBLE_EQ(e.scale.lower, 0.198);
  EXPECT_CONTAINS(e.scale.describe(), "99th percentile");

  // Fewer than 1 % of the pixels differ: the percentile is 0, so the largest error sets the scale.
  ImageF sparse = reference;
  sparse.at(7, 0, 0) = 0.5f;
  e = make_error_image(sparse, reference, nullptr, options);
  EXPECT_DOUBLE_EQ(e.scale.upper, 0.5);
  EXPECT_EQ(at(e, 7, 0), (Rgb8{255, 255, 255}));
  // No error at all: a fixed scale, everything black.
  e = make_error_image(reference, reference, nullptr, options);
  EXPECT_DOUBLE_EQ(e.scale.upper, 1.0);
  EXPECT_DOUBLE_EQ(e.scale.lower, 1e-3);
}

TEST(ErrorImage, NonFiniteTestTexelsAreMagenta) {
  const ImageF reference = constant(3, 1, 2, 1.0f);
  ImageF test = reference;
  test.at(0, 0, 1) = kNaN;
  test.at(1, 0, 0) = kInf;
  for (ErrorMetric metric : {ErrorMetric::Relative, ErrorMetric::Absolute, ErrorMetric::Signed}) {
    ErrorImageOptions options;
    options.metric = metric;
    const ErrorImage e = make_error_image(test, reference, nullptr, options);
    EXPECT_EQ(at(e, 0, 0), kNonFiniteColour) << error_metric_name(metric);
    EXPECT_EQ(at(e, 1, 0), kNonFiniteColour) << error_metric_name(metric);
    EXPECT_EQ(at(e, 2, 0), (Rgb8{0, 0, 0})) << error_metric_name(metric);
    if (metric == ErrorMetric::Absolute) {
      EXPECT_EQ(e.scale.upper, 1.0) << "NaN must not reach the scale";
    }
  }
  // A NaN in a channel that is not compared does not count.
  ErrorImageOptions only_first;
  only_first.channels = {0};
  EXPECT_EQ(at(make_error_image(test, reference, nullptr, only_first), 0, 0), (Rgb8{0, 0, 0}));
}

TEST(ErrorImage, ColourBarShowsTheRampBelowTheImage) {
  const uint32_t w = 64, h = 5;
  const ImageF image = constant(w, h, 3, 1.0f);
  const ErrorImage e = make_error_image(image, image);
  ASSERT_EQ(e.height, h + kErrorBarGapRows + kErrorBarRows);
  for (uint32_t y = h; y < h + kErrorBarGapRows; ++y) EXPECT_EQ(at(e, w / 2, y), kMaskedOutColour) << "gap row " << y;
  const uint32_t bar = h + kBarStart;
  // Every bar row is the same, each column samples the ramp at its centre, and brightness rises.
  for (uint32_t x = 0; x < w; ++x) {
    const Rgb8 top = at(e, x, bar);
    EXPECT_EQ(top, sequential_ramp((x + 0.5) / w)) << "column " << x;
    EXPECT_EQ(at(e, x, e.height - 1), top) << "column " << x;
    if (x > 0) {
      EXPECT_GE(luminance(top), luminance(at(e, x - 1, bar))) << "column " << x;
    }
  }
  EXPECT_LT(luminance(at(e, 0, bar)), 5.0);
  EXPECT_GT(luminance(at(e, w - 1, bar)), 250.0);

  // The diverging bar: light blue at the left, black in the middle, light red at the right.
  ErrorImageOptions options;
  options.metric = ErrorMetric::Signed;
  const ErrorImage s = make_error_image(image, image, nullptr, options);
  const Rgb8 left = at(s, 0, bar), middle = at(s, w / 2, bar), right = at(s, w - 1, bar);
  EXPECT_GT(left.b, left.r);
  EXPECT_GT(right.r, right.b);
  EXPECT_LT(luminance(middle), 5.0);
}

TEST(ErrorImage, DescribesItsScale) {
  const ImageF image = constant(2, 2, 1, 1.0f);
  EXPECT_CONTAINS(make_error_image(image, image).scale.describe(), "0.001 (black) .. 1 (white), log10");
  ErrorImageOptions options;
  options.lower = 1e-4;
  options.upper = 0.5;
  EXPECT_CONTAINS(make_error_image(image, image, nullptr, options).scale.describe(), "0.0001 (black) .. 0.5 (white)");
  for (ErrorMetric m : {ErrorMetric::Relative, ErrorMetric::Absolute, ErrorMetric::Signed})
    EXPECT_EQ(parse_error_metric(error_metric_name(m)), m);
  EXPECT_CONTAINS(thrown_message<InputError>([] { parse_error_metric("squared"); }), "relative, absolute or signed");
}

TEST(ErrorImage, WritesAnRgbPngThatOiioReadsBack) {
  const fs::path dir = test_dir();
  const std::string path = (dir / "error.png").string();
  const ImageF reference = constant(10, 6, 3, 1.0f);
  ImageF test = reference;
  test.at(3, 2, 0) = kNaN;
  const ErrorImage e = make_error_image(test, reference);
  write_error_image(path, e);
  auto in = OIIO::ImageInput::open(path);
  ASSERT_TRUE(in) << OIIO::geterror();
  const OIIO::ImageSpec& spec = in->spec();
  EXPECT_EQ(spec.width, 10);
  EXPECT_EQ(spec.height, int(6 + kErrorBarGapRows + kErrorBarRows));
  ASSERT_EQ(spec.nchannels, 3);
  std::vector<uint8_t> bytes(size_t(spec.width) * spec.height * 3);
  ASSERT_TRUE(in->read_image(0, 0, 0, 3, OIIO::TypeUInt8, bytes.data())) << in->geterror();
  EXPECT_EQ(bytes, e.rgb8);
  // Atomic: only the target is left in the folder.
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) names.push_back(entry.path().filename().string());
  EXPECT_EQ(names, std::vector<std::string>{"error.png"});
}

TEST(ErrorImage, BadInputThrowsAndWritesNothing) {
  const fs::path dir = test_dir();
  const std::string path = (dir / "never.png").string();
  const ImageF image = constant(4, 3, 3, 1.0f);
  const auto attempt = [&](const ImageF& test, const ImageF& reference, const ImageF* mask,
                           const ErrorImageOptions& options) {
    return thrown_message<Error>([&] { write_error_image(path, make_error_image(test, reference, mask, options)); });
  };
  EXPECT_CONTAINS(attempt(image, constant(4, 2, 3, 1.0f), nullptr, {}), "4x2 with 3 channel(s)");
  EXPECT_CONTAINS(attempt(image, constant(4, 3, 1, 1.0f), nullptr, {}), "4x3 with 1 channel(s)");
  const ImageF rgb_mask = constant(4, 3, 3, 1.0f);
  EXPECT_CONTAINS(attempt(image, image, &rgb_mask, {}), "1-channel mask");
  ErrorImageOptions bad_channel;
  bad_channel.channels = {3};
  EXPECT_CONTAINS(attempt(image, image, nullptr, bad_channel), "channel index 3");
  ImageF bad_reference = image;
  bad_reference.at(1, 2, 0) = kNaN;
  EXPECT_CONTAINS(attempt(image, bad_reference, nullptr, {}), "pixel (1, 2)");
  for (auto [lower, upper] : {std::pair{0.0, 1.0}, std::pair{1.0, 1.0}, std::pair{2.0, 1.0}, std::pair{-1.0, 1.0}}) {
    ErrorImageOptions bad_range;
    bad_range.lower = lower;
    bad_range.upper = upper;
    EXPECT_CONTAINS(attempt(image, image, nullptr, bad_range), "0 < lower < upper");
  }
  ErrorImageOptions one_bound;
  one_bound.upper = 1.0;
  EXPECT_CONTAINS(attempt(image, image, nullptr, one_bound), "both bounds");
  // A missing folder: the writer names the file and leaves nothing behind.
  const std::string missing = (dir / "no-such-folder" / "error.png").string();
  EXPECT_CONTAINS(thrown_message<Error>([&] { write_error_image(missing, make_error_image(image, image)); }), missing);
  EXPECT_TRUE(fs::is_empty(dir));
}

}  // namespace
}  // namespace sgb
