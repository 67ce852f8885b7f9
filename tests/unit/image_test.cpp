// Host image module: EXR/PNG I/O, environment maps and their lookup convention, error metrics and
// golden comparison. Files go to a fresh folder per test under SGB_TEST_OUTPUT_DIR.
#include <gtest/gtest.h>

#include <OpenImageIO/deepdata.h>
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numbers>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "core/error.h"
#include "support/test_helpers.h"
#include "core/log.h"
#include "image/environment_map.h"
#include "image/golden.h"
#include "image/image_io.h"
#include "image/metrics.h"

namespace sgb {
namespace {

using test::thrown_message;
using test::WarningCapture;

namespace fs = std::filesystem;

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();

// The project's maps live in <repo>/scenes (the build defines SGB_SCENES_DIR).
fs::path scenes_dir() { return fs::path(SGB_SCENES_DIR); }

std::string scene_file(const char* name) {
  const fs::path path = scenes_dir() / name;
  EXPECT_TRUE(fs::exists(path)) << path << " is missing: the environment maps belong in the repository's scenes/";
  return path.string();
}

// A fresh, empty folder for the current test.
fs::path test_dir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
#ifdef SGB_TEST_OUTPUT_DIR
  const fs::path root = fs::path(SGB_TEST_OUTPUT_DIR);
#else
  const fs::path root = fs::temp_directory_path() / "sgb-test-output";
#endif
  const fs::path dir = root / "image_test" / (std::string(info->test_suite_name()) + "." + info->name());
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::vector<std::string> list_dir(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) names.push_back(entry.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}



// Sets (or, with nullptr, unsets) an environment variable for the scope.
class ScopedEnv {
 public:
  ScopedEnv(const char* name, const char* value) : name_(name) {
    if (const char* old = std::getenv(name)) previous_ = old;
    if (value) {
      setenv(name, value, 1);
    } else {
      unsetenv(name);
    }
  }
  ~ScopedEnv() {
    if (previous_) {
      setenv(name_.c_str(), previous_->c_str(), 1);
    } else {
      unsetenv(name_.c_str());
    }
  }

 private:
  std::string name_;
  std::optional<std::string> previous_;
};

ImageF ramp_image(uint32_t w, uint32_t h, uint32_t c) {
  ImageF image(w, h, c);
  for (size_t i = 0; i < image.texels.size(); ++i) image.texels[i] = 0.01f * float(i) - 0.3f;
  return image;
}

const ImageAttribute* find_attribute(const std::vector<ImageAttribute>& metadata, const std::string& name) {
  for (const ImageAttribute& a : metadata) {
    if (a.name == name) return &a;
  }
  return nullptr;
}

// Reads any image with OIIO as 8-bit, independently of the module under test.
std::vector<uint8_t> read_bytes(const std::string& path, int& width, int& height, int& channels) {
  auto in = OIIO::ImageInput::open(path);
  if (!in) {
    ADD_FAILURE() << "OIIO cannot open " << path << ": " << OIIO::geterror();
    return {};
  }
  const OIIO::ImageSpec& spec = in->spec();
  width = spec.width;
  height = spec.height;
  channels = spec.nchannels;
  std::vector<uint8_t> bytes(size_t(width) * height * channels);
  EXPECT_TRUE(in->read_image(0, 0, 0, channels, OIIO::TypeUInt8, bytes.data())) << in->geterror();
  return bytes;
}

double luminance(const ImageF& image, uint32_t x, uint32_t y) {
  return 0.2126 * image.at(x, y, 0) + 0.7152 * image.at(x, y, 1) + 0.0722 * image.at(x, y, 2);
}

// ---------------------------------------------------------------------------------------------
// EXR and PNG output, EXR input

TEST(ExrIo, FloatRoundTripKeepsTexelsChannelNamesAndMetadata) {
  const fs::path dir = test_dir();
  ImageF image = ramp_image(7, 5, 4);
  image.at(3, 2, 1) = 1.0e6f;  // beyond half's range: float32 must keep it
  image.at(4, 1, 2) = 1.0e-7f;
  const std::string path = (dir / "round_trip.exr").string();
  write_exr(path, image,
            {ImageAttribute::string("render:scene", "paper_scene"), ImageAttribute::integer("render:samples", 1024),
             ImageAttribute::integer("render:offset", -7),
             ImageAttribute::real("render:passMs:sg-direct", 12.345678901234)});

  const ExrContents read = read_exr(path);
  ASSERT_EQ(read.image.width, 7u);
  ASSERT_EQ(read.image.height, 5u);
  ASSERT_EQ(read.image.channels, 4u);
  EXPECT_EQ(read.channel_names, (std::vector<std::string>{"R", "G", "B", "A"}));
  EXPECT_EQ(read.image.texels, image.texels);  // float32 is exact

  const ImageAttribute* scene = find_attribute(read.metadata, "render:scene");
  ASSERT_NE(scene, nullptr);
  EXPECT_EQ(scene->type, ImageAttribute::Type::String);
  EXPECT_EQ(scene->s, "paper_scene");
  const ImageAttribute* samples = find_attribute(read.metadata, "render:samples");
  ASSERT_NE(samples, nullptr);
  EXPECT_EQ(samples->type, ImageAttribute::Type::Int);
  EXPECT_EQ(samples->i, 1024);
  const ImageAttribute* offset = find_attribute(read.metadata, "render:offset");
  ASSERT_NE(offset, nullptr);
  EXPECT_EQ(offset->i, -7);
  const ImageAttribute* pass_ms = find_attribute(read.metadata, "render:passMs:sg-direct");
  ASSERT_NE(pass_ms, nullptr);
  EXPECT_EQ(pass_ms->type, ImageAttribute::Type::Float);
  EXPECT_DOUBLE_EQ(pass_ms->f, 12.345678901234);
  const ImageAttribute* compression = find_attribute(read.metadata, "compression");
  ASSERT_NE(compression, nullptr);
  EXPECT_EQ(compression->s, "zip");
  // Attributes that are neither strings nor scalars come back as text.
  const ImageAttribute* window = find_attribute(read.metadata, "screenWindowCenter");
  ASSERT_NE(window, nullptr);
  EXPECT_EQ(window->type, ImageAttribute::Type::String);
  EXPECT_EQ(window->s, "0, 0");
}

TEST(ExrIo, HalfRoundTripIsWithinHalfPrecisionAndStoredAsHalf) {
  const fs::path dir = test_dir();
  ImageF image(16, 8, 3);
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> value(-100.0f, 100.0f);
  for (float& v : image.texels) v = value(rng);
  const std::string path = (dir / "half.exr").string();
  write_exr(path, image, {ImageAttribute::string("note", "half")}, ExrWriteOptions{.half = true, .channel_names = {}});

  auto in = OIIO::ImageInput::open(path);
  ASSERT_TRUE(in) << OIIO::geterror();
  EXPECT_EQ(in->spec().format, OIIO::TypeHalf);
  in.reset();

  const ExrContents read = read_exr(path);
  ASSERT_EQ(read.image.texels.size(), image.texels.size());
  for (size_t i = 0; i < image.texels.size(); ++i) {
    // 11 significant bits: relative rounding error at most 2^-11.
    EXPECT_NEAR(read.image.texels[i], image.texels[i], std::fabs(image.texels[i]) * 0x1p-11f + 1e-7f) << "texel " << i;
  }
  EXPECT_EQ(find_attribute(read.metadata, "note")->s, "half");
}

TEST(ExrIo, HalfOverflowIsLoggedAndReadsBackAsInfinite) {
  const fs::path dir = test_dir();
  ImageF image(2, 2, 3);
  image.at(1, 1, 0) = 70000.0f;  // rooitou's sun has red 69,120
  image.at(0, 1, 2) = -1.0e6f;
  image.at(0, 0, 1) = 65504.0f;  // the largest finite half: no overflow
  const std::string path = (dir / "overflow.exr").string();
  WarningCapture capture;
  write_exr(path, image, {}, ExrWriteOptions{.half = true, .channel_names = {}});
  ASSERT_EQ(capture.warnings.size(), 1u);
  EXPECT_CONTAINS(capture.warnings[0], "2 finite texel values");
  EXPECT_CONTAINS(capture.warnings[0], path);
  const std::string message = thrown_message<InputError>([&] { read_exr(path); });
  EXPECT_CONTAINS(message, "2 of 12 texel values are NaN or Inf");
}

TEST(ExrIo, DefaultAndCustomChannelNames) {
  const fs::path dir = test_dir();
  const std::string grey = (dir / "grey.exr").string();
  write_exr(grey, ramp_image(3, 2, 1));
  EXPECT_EQ(read_exr(grey).channel_names, (std::vector<std::string>{"Y"}));
  const std::string rgb = (dir / "rgb.exr").string();
  write_exr(rgb, ramp_image(3, 2, 3));
  EXPECT_EQ(read_exr(rgb).channel_names, (std::vector<std::string>{"R", "G", "B"}));

  // OpenEXR stores channels sorted by name, so they may come back reordered: data must follow names.
  const std::vector<std::string> names = {"variance", "R", "depth", "G", "B"};
  ImageF image(4, 3, 5);
  for (uint32_t y = 0; y < 3; ++y) {
    for (uint32_t x = 0; x < 4; ++x) {
      for (uint32_t c = 0; c < 5; ++c) image.at(x, y, c) = float(100 * c + 10 * y + x);
    }
  }
  const std::string custom = (dir / "custom.exr").string();
  write_exr(custom, image, {}, ExrWriteOptions{.half = false, .channel_names = names});
  const ExrContents read = read_exr(custom);
  ASSERT_EQ(read.channel_names.size(), 5u);
  EXPECT_EQ(read.channel_names, (std::vector<std::string>{"R", "G", "B", "depth", "variance"}));
  for (uint32_t c = 0; c < 5; ++c) {
    const auto it = std::find(read.channel_names.begin(), read.channel_names.end(), names[c]);
    ASSERT_NE(it, read.channel_names.end()) << names[c];
    const uint32_t rc = uint32_t(it - read.channel_names.begin());
    for (uint32_t y = 0; y < 3; ++y) {
      for (uint32_t x = 0; x < 4; ++x) EXPECT_EQ(read.image.at(x, y, rc), image.at(x, y, c)) << names[c];
    }
  }
}

TEST(ExrIo, RejectsInconsistentImagesNamesAndMetadata) {
  const fs::path dir = test_dir();
  const std::string path = (dir / "bad.exr").string();
  const ImageF image = ramp_image(4, 4, 3);

  ImageF short_image = image;
  short_image.texels.pop_back();
  EXPECT_CONTAINS(thrown_message<Error>([&] { write_exr(path, short_image); }), path);
  EXPECT_CONTAINS(thrown_message<Error>([&] { write_exr(path, ImageF()); }), "0x0");
  EXPECT_CONTAINS(thrown_message<Error>([&] {
                    write_exr(path, image, {}, ExrWriteOptions{.half = false, .channel_names = {"R", "G"}});
                  }),
                  "2 channel names given for an image with 3 channels");
  EXPECT_CONTAINS(thrown_message<Error>([&] {
                    write_exr(path, image, {}, ExrWriteOptions{.half = false, .channel_names = {"R", "G", "R"}});
                  }),
                  "'R' is given twice");
  EXPECT_CONTAINS(thrown_message<Error>([&] {
                    write_exr(path, image, {ImageAttribute::integer("big", int64_t(1) << 40)});
                  }),
                  "does not fit EXR's 32-bit int");
  EXPECT_CONTAINS(thrown_message<Error>([&] {
                    write_exr(path, image, {ImageAttribute::string("compression", "piz")});
                  }),
                  "reserved");
  EXPECT_TRUE(list_dir(dir).empty());
}

TEST(ExrIo, AtomicWritesLeaveNoTemporaryFiles) {
  const fs::path dir = test_dir();
  const std::string exr = (dir / "frame.exr").string();
  const std::string png = (dir / "frame.png").string();
  for (int i = 0; i < 3; ++i) {
    ImageF image(8, 4, 3);
    std::fill(image.texels.begin(), image.texels.end(), float(i));
    write_exr(exr, image);  // overwrites the previous one
    write_png_preview(png, image);
  }
  EXPECT_EQ(list_dir(dir), (std::vector<std::string>{"frame.exr", "frame.png"}));
  const ExrContents read = read_exr(exr);
  EXPECT_EQ(read.image.at(5, 3, 2), 2.0f);  // the last write won
}

TEST(ExrIo, WritingIntoAMissingFolderThrowsWithThePathAndLeavesNothing) {
  const fs::path dir = test_dir();
  const std::string exr = (dir / "missing" / "frame.exr").string();
  const std::string exr_message = thrown_message<Error>([&] { write_exr(exr, ramp_image(4, 4, 3)); });
  EXPECT_CONTAINS(exr_message, exr);
  EXPECT_CONTAINS(exr_message, "does not exist");
  const std::string png = (dir / "missing" / "frame.png").string();
  EXPECT_CONTAINS(thrown_message<Error>([&] { write_png_preview(png, ramp_image(4, 4, 3)); }), png);
  EXPECT_FALSE(fs::exists(dir / "missing"));
  EXPECT_TRUE(list_dir(dir).empty());

  // A folder where the file should go is refused too, without leaving a temporary file.
  fs::create_directory(dir / "taken.exr");
  EXPECT_CONTAINS(thrown_message<Error>([&] { write_exr((dir / "taken.exr").string(), ramp_image(4, 4, 3)); }),
                  "a folder of that name exists");
  EXPECT_EQ(list_dir(dir), (std::vector<std::string>{"taken.exr"}));
}

TEST(PngPreview, WritesSrgbEncodedBytesThatOiioReadsBack) {
  const fs::path dir = test_dir();
  ImageF image(3, 2, 4);  // the 4th channel is ignored
  const float texels[3 * 2][4] = {
      {0.0f, 0.5f, 1.0f, 9.0f},     {0.18f, 0.001f, 4.0f, 9.0f}, {-1.0f, kNaN, kInf, 9.0f},
      {0.25f, 0.09f, 0.0005f, 9.0f}, {0.0f, 0.0f, 0.0f, 9.0f},    {1.0f, 1.0f, 1.0f, 9.0f},
  };
  for (size_t p = 0; p < 6; ++p) std::copy(texels[p], texels[p] + 4, &image.texels[p * 4]);
  const std::string path = (dir / "preview.png").string();
  write_png_preview(path, image);

  int w = 0, h = 0, c = 0;
  std::vector<uint8_t> bytes = read_bytes(path, w, h, c);
  ASSERT_EQ(w, 3);
  ASSERT_EQ(h, 2);
  ASSERT_EQ(c, 3);
  // sRGB(0.5) = 1.055 * 0.5^(1/2.4) - 0.055 = 0.7354 -> 188; sRGB(0.18) = 0.4614 -> 118;
  // sRGB(0.001) = 12.92 * 0.001 = 0.0129 -> 3; above 1 clamps to 255, below 0 and NaN give 0.
  EXPECT_EQ((std::vector<uint8_t>(bytes.begin(), bytes.begin() + 9)),
            (std::vector<uint8_t>{0, 188, 255, 118, 3, 255, 0, 0, 255}));

  // One stop up: 0.25 -> 0.5 -> 188, 0.09 -> 0.18 -> 118, 0.0005 -> 0.001 -> 3.
  write_png_preview(path, image, 1.0f);
  bytes = read_bytes(path, w, h, c);
  EXPECT_EQ((std::vector<uint8_t>(bytes.begin() + 9, bytes.begin() + 12)), (std::vector<uint8_t>{188, 118, 3}));

  // One channel: grey.
  ImageF grey(2, 1, 1);
  grey.texels = {0.5f, 0.18f};
  const std::string grey_path = (dir / "grey.png").string();
  write_png_preview(grey_path, grey);
  bytes = read_bytes(grey_path, w, h, c);
  EXPECT_EQ(c, 1);
  EXPECT_EQ(bytes, (std::vector<uint8_t>{188, 118}));
}

TEST(ReadExr, RejectsFilesThatAreNotExr) {
  const fs::path dir = test_dir();
  const std::string text = (dir / "notes.exr").string();
  std::ofstream(text) << "this is not an image\n";
  const std::string text_message = thrown_message<InputError>([&] { read_exr(text); });
  EXPECT_CONTAINS(text_message, text);
  EXPECT_CONTAINS(text_message, "not a valid OpenEXR file");

  const std::string renamed = (dir / "renamed_hdr.exr").string();
  fs::copy_file(scene_file("rooitou_park_1k.hdr"), renamed);
  const std::string hdr_message = thrown_message<InputError>([&] { read_exr(renamed); });
  EXPECT_CONTAINS(hdr_message, renamed);
  EXPECT_CONTAINS(hdr_message, "not a valid OpenEXR file");

  const std::string missing = (dir / "missing.exr").string();
  EXPECT_CONTAINS(thrown_message<InputError>([&] { read_exr(missing); }), "does not exist");
}

TEST(ReadExr, RejectsImagesLargerThanTheLimitBeforeReading) {
  const fs::path dir = test_dir();
  const std::string path = (dir / "big.exr").string();
  write_exr(path, ramp_image(64, 32, 3));
  const std::string message = thrown_message<InputError>([&] { read_exr(path, 1000); });
  EXPECT_CONTAINS(message, path);
  EXPECT_CONTAINS(message, "64x32 = 2048 pixels");
  EXPECT_CONTAINS(message, "limit of 1000");
  EXPECT_EQ(read_exr(path, 2048).image.width, 64u);
}

TEST(ReadExr, RejectsNonFiniteTexelsSayingHowMany) {
  const fs::path dir = test_dir();
  ImageF image = ramp_image(5, 4, 3);
  image.at(2, 1, 0) = kNaN;
  image.at(4, 3, 2) = kInf;
  image.at(0, 3, 1) = -kInf;
  const std::string path = (dir / "nan.exr").string();
  write_exr(path, image);
  const std::string message = thrown_message<InputError>([&] { read_exr(path); });
  EXPECT_CONTAINS(message, path);
  EXPECT_CONTAINS(message, "3 of 60 texel values are NaN or Inf");
  EXPECT_CONTAINS(message, "pixel (2, 1), channel 'R'");
}

TEST(ReadExr, AllowNonFiniteReturnsNaNAndInfTexelsAsTheyAre) {
  const fs::path dir = test_dir();
  ImageF image = ramp_image(5, 4, 3);
  image.at(2, 1, 0) = kNaN;
  image.at(4, 3, 2) = kInf;
  image.at(0, 3, 1) = -kInf;
  const std::string path = (dir / "nan.exr").string();
  write_exr(path, image, {ImageAttribute::integer("sgbounce:spp", 3)});

  ExrReadOptions options;
  options.allow_non_finite = true;
  const ExrContents read = read_exr(path, options);
  ASSERT_EQ(read.image.texels.size(), image.texels.size());
  EXPECT_EQ(read.channel_names, (std::vector<std::string>{"R", "G", "B"}));
  EXPECT_TRUE(std::isnan(read.image.at(2, 1, 0)));
  EXPECT_EQ(read.image.at(4, 3, 2), kInf);
  EXPECT_EQ(read.image.at(0, 3, 1), -kInf);
  size_t non_finite = 0;
  for (size_t i = 0; i < image.texels.size(); ++i) {
    if (!std::isfinite(read.image.texels[i])) {
      ++non_finite;
      continue;
    }
    EXPECT_EQ(read.image.texels[i], image.texels[i]) << "texel " << i;
  }
  EXPECT_EQ(non_finite, 3u);
  EXPECT_EQ(find_attribute(read.metadata, "sgbounce:spp")->i, 3);

  // The default (and the explicit option false) still rejects the file; the size cap still holds.
  EXPECT_CONTAINS(thrown_message<InputError>([&] { read_exr(path, ExrReadOptions{}); }),
                  "3 of 60 texel values are NaN or Inf");
  EXPECT_CONTAINS(thrown_message<InputError>([&] { read_exr(path, ExrReadOptions{.max_pixels = 19, .allow_non_finite = true}); }),
                  "limit of 19");
  EXPECT_EQ(read_exr(path, ExrReadOptions{.max_pixels = 20, .allow_non_finite = true}).image.width, 5u);
}

TEST(ReadExr, RejectsDeepImages) {
  const fs::path dir = test_dir();
  const std::string path = (dir / "deep.exr").string();
  OIIO::ImageSpec spec(2, 2, 2, OIIO::TypeFloat);
  spec.channelnames = {"A", "Z"};
  spec.alpha_channel = 0;
  spec.z_channel = 1;
  spec.deep = true;
  OIIO::DeepData deep;
  deep.init(spec);
  for (int p = 0; p < 4; ++p) {
    deep.set_samples(p, 1);
    deep.set_deep_value(p, 0, 0, 1.0f);
    deep.set_deep_value(p, 1, 0, 2.0f);
  }
  auto out = OIIO::ImageOutput::create("openexr");
  ASSERT_TRUE(out);
  ASSERT_TRUE(out->open(path, spec)) << out->geterror();
  ASSERT_TRUE(out->write_deep_image(deep)) << out->geterror();
  ASSERT_TRUE(out->close());
  const std::string message = thrown_message<InputError>([&] { read_exr(path); });
  EXPECT_CONTAINS(message, path);
  EXPECT_CONTAINS(message, "it is a deep image");
}

// ---------------------------------------------------------------------------------------------
// Environment maps

TEST(EnvironmentMap, RooitouParkHasItsSizeAndTheSunWhereExpected) {
  const std::string path = scene_file("rooitou_park_1k.hdr");
  WarningCapture capture;
  const EnvironmentMap map = load_environment_map(path);
  EXPECT_TRUE(capture.warnings.empty());
  EXPECT_EQ(map.path, path);
  ASSERT_EQ(map.radiance.width, 1024u);
  ASSERT_EQ(map.radiance.height, 512u);
  ASSERT_EQ(map.radiance.channels, 3u);
  EXPECT_EQ(map.replaced_texels, 0u);

  uint32_t best_x = 0, best_y = 0;
  double best = -1.0;
  for (uint32_t y = 0; y < 512; ++y) {
    for (uint32_t x = 0; x < 1024; ++x) {
      if (luminance(map.radiance, x, y) > best) {
        best = luminance(map.radiance, x, y);
        best_x = x;
        best_y = y;
      }
    }
  }
  // The low sun (about 10 degrees up), peak Y about 64,890 (scenes/README).
  EXPECT_NEAR((best_x + 0.5) / 1024.0, 0.600, 0.01);
  EXPECT_NEAR((best_y + 0.5) / 512.0, 0.442, 0.01);
  EXPECT_NEAR(best, 64890.0, 0.01 * 64890.0);
}

TEST(EnvironmentMap, HdrAndExrVersionsAgreeWithinRgbePrecision) {
  const EnvironmentMap hdr = load_environment_map(scene_file("rooitou_park_1k.hdr"));
  const EnvironmentMap exr = load_environment_map(scene_file("rooitou_park_1k.exr"));
  ASSERT_EQ(hdr.radiance.width, exr.radiance.width);
  ASSERT_EQ(hdr.radiance.height, exr.radiance.height);
  // RGBE keeps 8 mantissa bits for the largest channel of a texel, sharing its exponent with the others.
  const uint32_t samples[][2] = {{0, 0}, {614, 226}, {100, 100}, {512, 256}, {900, 400}, {1023, 511}, {300, 50}};
  for (const auto& s : samples) {
    const uint32_t x = s[0], y = s[1];
    const float largest = std::max({hdr.radiance.at(x, y, 0), hdr.radiance.at(x, y, 1), hdr.radiance.at(x, y, 2)});
    for (uint32_t c = 0; c < 3; ++c) {
      EXPECT_NEAR(hdr.radiance.at(x, y, c), exr.radiance.at(x, y, c), 0.01f * largest + 1e-6f)
          << "texel (" << x << ", " << y << ") channel " << c;
    }
  }
}

TEST(EnvironmentMap, ProjectMapsLoadCleanly) {
  for (const char* name :
       {"rooitou_park_1k.hdr", "rooitou_park_1k.exr", "kloofendal_overcast_1k.hdr", "st_fagans_interior_1k.hdr"}) {
    WarningCapture capture;
    const EnvironmentMap map = load_environment_map(scene_file(name));
    EXPECT_EQ(map.radiance.width, 1024u) << name;
    EXPECT_EQ(map.radiance.height, 512u) << name;
    EXPECT_EQ(map.replaced_texels, 0u) << name;
    EXPECT_TRUE(capture.warnings.empty()) << name;
  }
}

TEST(EnvironmentMap, ExtensionIsCaseInsensitive) {
  const fs::path dir = test_dir();
  fs::copy_file(scene_file("rooitou_park_1k.exr"), dir / "map.EXR");
  fs::copy_file(scene_file("kloofendal_overcast_1k.hdr"), dir / "map.Hdr");
  EXPECT_EQ(load_environment_map((dir / "map.EXR").string()).radiance.width, 1024u);
  EXPECT_EQ(load_environment_map((dir / "map.Hdr").string()).radiance.width, 1024u);
}

TEST(EnvironmentMap, RejectsOtherExtensions) {
  const fs::path dir = test_dir();
  const std::string png = (dir / "sky.png").string();
  write_png_preview(png, ramp_image(8, 4, 3));
  const std::string message = thrown_message<InputError>([&] { load_environment_map(png); });
  EXPECT_CONTAINS(message, png);
  EXPECT_CONTAINS(message, "'.png'");
  EXPECT_CONTAINS(message, ".hdr");
  EXPECT_CONTAINS(message, ".exr");
  const std::string bare = (dir / "sky").string();
  fs::copy_file(scene_file("rooitou_park_1k.exr"), bare);
  EXPECT_CONTAINS(thrown_message<InputError>([&] { load_environment_map(bare); }), "extension is ''");
}

TEST(EnvironmentMap, RejectsContentsThatDoNotMatchTheExtension) {
  const fs::path dir = test_dir();
  const std::string exr_as_hdr = (dir / "exr_inside.hdr").string();
  fs::copy_file(scene_file("rooitou_park_1k.exr"), exr_as_hdr);
  const std::string hdr_message = thrown_message<InputError>([&] { load_environment_map(exr_as_hdr); });
  EXPECT_CONTAINS(hdr_message, exr_as_hdr);
  EXPECT_CONTAINS(hdr_message, "the extension says Radiance HDR");

  const std::string hdr_as_exr = (dir / "hdr_inside.exr").string();
  fs::copy_file(scene_file("rooitou_park_1k.hdr"), hdr_as_exr);
  const std::string exr_message = thrown_message<InputError>([&] { load_environment_map(hdr_as_exr); });
  EXPECT_CONTAINS(exr_message, hdr_as_exr);
  EXPECT_CONTAINS(exr_message, "the extension says OpenEXR");

  EXPECT_CONTAINS(thrown_message<InputError>([&] { load_environment_map((dir / "none.hdr").string()); }),
                  "does not exist");
}

TEST(EnvironmentMap, ReplacesNanInfAndNegativeTexelsWithZeroAndWarnsOnce) {
  const fs::path dir = test_dir();
  ImageF image = ramp_image(8, 4, 3);
  for (float& v : image.texels) v = std::fabs(v) + 0.5f;
  image.at(1, 0, 0) = kNaN;
  image.at(2, 1, 1) = kInf;
  image.at(3, 2, 2) = -kInf;
  image.at(4, 3, 0) = -0.5f;
  image.at(7, 3, 2) = -1.0e-6f;
  const std::string path = (dir / "broken.exr").string();
  write_exr(path, image);

  WarningCapture capture;
  const EnvironmentMap map = load_environment_map(path);
  EXPECT_EQ(map.replaced_texels, 5u);
  ASSERT_EQ(capture.warnings.size(), 1u);
  EXPECT_CONTAINS(capture.warnings[0], path);
  EXPECT_CONTAINS(capture.warnings[0], "set 5 texel values to 0 (3 NaN or Inf, 2 negative)");
  ASSERT_EQ(map.radiance.texels.size(), image.texels.size());
  for (uint32_t y = 0; y < 4; ++y) {
    for (uint32_t x = 0; x < 8; ++x) {
      for (uint32_t c = 0; c < 3; ++c) {
        const float original = image.at(x, y, c);
        const float expected = std::isfinite(original) && original >= 0.0f ? original : 0.0f;
        EXPECT_EQ(map.radiance.at(x, y, c), expected) << x << ", " << y << ", " << c;
      }
    }
  }
}

TEST(EnvironmentMap, DropsAlphaAndRejectsOneAndTwoChannelMaps) {
  const fs::path dir = test_dir();
  const ImageF rgba = ramp_image(6, 3, 4);
  ImageF positive = rgba;
  for (float& v : positive.texels) v = std::fabs(v);
  const std::string rgba_path = (dir / "rgba.exr").string();
  write_exr(rgba_path, positive);
  const EnvironmentMap map = load_environment_map(rgba_path);
  ASSERT_EQ(map.radiance.channels, 3u);
  EXPECT_EQ(map.radiance.at(5, 2, 0), positive.at(5, 2, 0));
  EXPECT_EQ(map.radiance.at(5, 2, 2), positive.at(5, 2, 2));
  EXPECT_EQ(map.radiance.at(1, 1, 1), positive.at(1, 1, 1));

  const std::string grey = (dir / "grey.exr").string();
  write_exr(grey, ramp_image(6, 3, 1));
  const std::string grey_message = thrown_message<InputError>([&] { load_environment_map(grey); });
  EXPECT_CONTAINS(grey_message, grey);
  EXPECT_CONTAINS(grey_message, "1 channel(s) (Y)");
  const std::string two = (dir / "two.exr").string();
  write_exr(two, ramp_image(6, 3, 2));
  EXPECT_CONTAINS(thrown_message<InputError>([&] { load_environment_map(two); }), "2 channel(s)");

  // Three channels that are not R, G, B.
  const std::string xyz = (dir / "xyz.exr").string();
  write_exr(xyz, positive, {}, ExrWriteOptions{.half = false, .channel_names = {"X", "Y", "Z", "W"}});
  EXPECT_CONTAINS(thrown_message<InputError>([&] { load_environment_map(xyz); }), "expected R, G, B");
}

TEST(EnvironmentMap, EnforcesDimensionLimits) {
  const std::string path = scene_file("rooitou_park_1k.exr");
  const std::string wide = thrown_message<InputError>(
      [&] { load_environment_map(path, EnvironmentMapLimits{.max_width = 1023, .max_height = 8192}); });
  EXPECT_CONTAINS(wide, path);
  EXPECT_CONTAINS(wide, "1024x512");
  EXPECT_CONTAINS(wide, "1023x8192");
  EXPECT_CONTAINS(thrown_message<InputError>([&] {
                    load_environment_map(path, EnvironmentMapLimits{.max_width = 16384, .max_height = 511});
                  }),
                  "16384x511");
  EXPECT_EQ(load_environment_map(path, EnvironmentMapLimits{.max_width = 1024, .max_height = 512}).radiance.height,
            512u);
}

// ---------------------------------------------------------------------------------------------
// Equirectangular convention: u = frac(atan2(d.x, -d.z) / 2 pi), v = acos(d.y) / pi

TEST(Equirect, AxesFollowTheConvention) {
  EXPECT_NEAR(direction_to_equirect(0, 1, 0).v, 0.0, 1e-12);  // +Y: zenith, row 0
  EXPECT_NEAR(direction_to_equirect(0, -1, 0).v, 1.0, 1e-12);
  const struct {
    double x, y, z, u;
  } axes[] = {{0, 0, -1, 0.0}, {1, 0, 0, 0.25}, {0, 0, 1, 0.5}, {-1, 0, 0, 0.75}};
  for (const auto& a : axes) {
    const EquirectUV uv = direction_to_equirect(a.x, a.y, a.z);
    EXPECT_NEAR(uv.u, a.u, 1e-12) << a.x << ", " << a.y << ", " << a.z;
    EXPECT_NEAR(uv.v, 0.5, 1e-12);
    double dx, dy, dz;
    equirect_to_direction(a.u, 0.5, dx, dy, dz);
    EXPECT_NEAR(dx, a.x, 1e-12);
    EXPECT_NEAR(dy, a.y, 1e-12);
    EXPECT_NEAR(dz, a.z, 1e-12);
  }
  double dx, dy, dz;
  equirect_to_direction(0.3, 0.0, dx, dy, dz);
  EXPECT_NEAR(dy, 1.0, 1e-12);
  // Not unit length in, same answer out.
  EXPECT_NEAR(direction_to_equirect(3, 0, 0).u, 0.25, 1e-12);
  // Just left of -Z wraps to just below 1, never to 1 itself.
  const double u = direction_to_equirect(-1e-300, 0, -1).u;
  EXPECT_GE(u, 0.0);
  EXPECT_LT(u, 1.0);
}

TEST(Equirect, RoundTripsRandomDirections) {
  std::mt19937_64 rng(12345);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  for (int i = 0; i < 100000; ++i) {
    double x = normal(rng), y = normal(rng), z = normal(rng);
    const double length = std::sqrt(x * x + y * y + z * z);
    x /= length;
    y /= length;
    z /= length;
    const EquirectUV uv = direction_to_equirect(x, y, z);
    ASSERT_GE(uv.u, 0.0);
    ASSERT_LT(uv.u, 1.0);
    ASSERT_GE(uv.v, 0.0);
    ASSERT_LE(uv.v, 1.0);
    double dx, dy, dz;
    equirect_to_direction(uv.u, uv.v, dx, dy, dz);
    ASSERT_NEAR(dx, x, 1e-9) << i;
    ASSERT_NEAR(dy, y, 1e-9) << i;
    ASSERT_NEAR(dz, z, 1e-9) << i;

    // And the other way, away from the poles where u is undefined.
    const double u = uniform(rng), v = 0.001 + 0.998 * uniform(rng);
    equirect_to_direction(u, v, dx, dy, dz);
    ASSERT_NEAR(dx * dx + dy * dy + dz * dz, 1.0, 1e-12);
    const EquirectUV back = direction_to_equirect(dx, dy, dz);
    const double du = std::fabs(back.u - u);
    ASSERT_LT(std::min(du, 1.0 - du), 1e-9) << i;
    ASSERT_NEAR(back.v, v, 1e-9) << i;
  }
}

// ---------------------------------------------------------------------------------------------
// Metrics

// 2x1 pixels, 2 channels. Differences x - y: pixel 0: (0, 1); pixel 1: (2, -1).
ImageF metrics_test() {
  ImageF image(2, 1, 2);
  image.texels = {1, 2, 3, 4};
  return image;
}
ImageF metrics_reference() {
  ImageF image(2, 1, 2);
  image.texels = {1, 1, 1, 5};
  return image;
}

TEST(Metrics, MatchHandComputedValues) {
  const ImageMetrics m = compare_images(metrics_test(), metrics_reference());
  EXPECT_EQ(m.pixels, 2u);
  EXPECT_EQ(m.non_finite, 0u);
  ASSERT_EQ(m.channels.size(), 2u);
  // Channel 0: d = 0, 2 against y = 1, 1.
  EXPECT_NEAR(m.channels[0].rmse, 1.41421356, 1e-8);           // sqrt((0 + 4) / 2)
  EXPECT_NEAR(m.channels[0].rel_mse, 1.98019802, 1e-8);        // (0 + 4 / 1.01) / 2
  EXPECT_NEAR(m.channels[0].mean_rel_error, 0.99009901, 1e-8);  // (0 + 2 / 1.01) / 2
  EXPECT_EQ(m.channels[0].max_abs, 2.0);
  // Channel 1: d = 1, -1 against y = 1, 5.
  EXPECT_NEAR(m.channels[1].rmse, 1.0, 1e-12);
  EXPECT_NEAR(m.channels[1].rel_mse, 0.51504151, 1e-8);         // (1 / 1.01 + 1 / 25.01) / 2
  EXPECT_NEAR(m.channels[1].mean_rel_error, 0.59484990, 1e-8);  // (1 / 1.01 + 1 / 5.01) / 2
  EXPECT_EQ(m.channels[1].max_abs, 1.0);
  // All four texels together.
  EXPECT_NEAR(m.total.rmse, 1.22474487, 1e-8);           // sqrt((0 + 1 + 4 + 1) / 4)
  EXPECT_NEAR(m.total.rel_mse, 1.24761977, 1e-8);        // (1 / 1.01 + 4 / 1.01 + 1 / 25.01) / 4
  EXPECT_NEAR(m.total.mean_rel_error, 0.79247446, 1e-8);  // (1 / 1.01 + 2 / 1.01 + 1 / 5.01) / 4
  EXPECT_EQ(m.total.max_abs, 2.0);
  EXPECT_EQ(kRelMseEpsilon, 0.01);

  const ImageMetrics same = compare_images(metrics_reference(), metrics_reference());
  EXPECT_EQ(same.total.rmse, 0.0);
  EXPECT_EQ(same.total.rel_mse, 0.0);
  EXPECT_EQ(same.total.max_abs, 0.0);
}

TEST(Metrics, MaskRestrictsEveryMetric) {
  ImageF mask(2, 1, 1);
  mask.texels = {0.5f, 0.75f};  // 0.5 is not > 0.5: only pixel 1 counts
  const ImageMetrics m = compare_images(metrics_test(), metrics_reference(), &mask);
  EXPECT_EQ(m.pixels, 1u);
  EXPECT_NEAR(m.channels[0].rmse, 2.0, 1e-12);
  EXPECT_NEAR(m.channels[0].rel_mse, 3.96039604, 1e-8);  // 4 / 1.01
  EXPECT_NEAR(m.channels[1].rel_mse, 0.03998401, 1e-8);  // 1 / 25.01
  EXPECT_NEAR(m.channels[1].mean_rel_error, 0.19960080, 1e-8);  // 1 / 5.01
  EXPECT_NEAR(m.total.rmse, 1.58113883, 1e-8);  // sqrt((4 + 1) / 2)
  EXPECT_EQ(m.total.max_abs, 2.0);

  mask.texels = {0.0f, 0.0f};
  EXPECT_CONTAINS(thrown_message<Error>([&] { compare_images(metrics_test(), metrics_reference(), &mask); }),
                  "the mask excludes every pixel");
}

TEST(Metrics, MismatchedSizesThrowNamingBoth) {
  ImageF tall(1, 2, 2);
  const std::string message = thrown_message<Error>([&] { compare_images(metrics_test(), tall); });
  EXPECT_CONTAINS(message, "2x1 with 2 channel(s)");
  EXPECT_CONTAINS(message, "1x2 with 2 channel(s)");
  EXPECT_CONTAINS(thrown_message<Error>([&] { compare_images(metrics_test(), ImageF(2, 1, 3)); }),
                  "2x1 with 3 channel(s)");
  const ImageF rgb_mask(2, 1, 3);
  EXPECT_CONTAINS(thrown_message<Error>([&] { compare_images(metrics_test(), metrics_reference(), &rgb_mask); }),
                  "1-channel mask");
}

TEST(Metrics, NonFiniteTestTexelsAreCountedAndMakeMaxAbsInfinite) {
  ImageF test = metrics_test();
  test.texels[1] = kNaN;  // pixel 0, channel 1
  test.texels[3] = kInf;  // pixel 1, channel 1
  const ImageMetrics m = compare_images(test, metrics_reference());
  EXPECT_EQ(m.non_finite, 2u);
  EXPECT_TRUE(std::isinf(m.total.max_abs));
  EXPECT_TRUE(std::isinf(m.channels[1].max_abs));
  EXPECT_TRUE(std::isinf(m.total.rel_mse));
  // The finite channel keeps its numbers.
  EXPECT_NEAR(m.channels[0].rmse, 1.41421356, 1e-8);
  EXPECT_EQ(m.channels[0].max_abs, 2.0);

  ImageF bad_reference = metrics_reference();
  bad_reference.texels[0] = kNaN;
  EXPECT_CONTAINS(thrown_message<Error>([&] { compare_images(metrics_test(), bad_reference); }),
                  "1 NaN or Inf texel values");
}

// ---------------------------------------------------------------------------------------------
// Golden comparison

ImageF golden_image() {
  ImageF image(8, 4, 3);
  for (uint32_t y = 0; y < 4; ++y) {
    for (uint32_t x = 0; x < 8; ++x) {
      for (uint32_t c = 0; c < 3; ++c) image.at(x, y, c) = 0.1f + 0.05f * float(x) + 0.1f * float(y) + 0.2f * float(c);
    }
  }
  return image;
}

TEST(Golden, PassesWithinThresholds) {
  const ScopedEnv no_update("SGB_UPDATE_GOLDENS", nullptr);
  const fs::path dir = test_dir();
  const std::string golden = (dir / "case.exr").string();
  write_exr(golden, golden_image());
  ImageF actual = golden_image();
  actual.at(3, 2, 1) += 1e-3f;
  const GoldenResult r =
      compare_with_golden(actual, golden, (dir / "out").string(), "Golden.Pass", GoldenThresholds{});
  EXPECT_TRUE(r.passed) << r.message;
  EXPECT_FALSE(r.updated);
  EXPECT_CONTAINS(r.message, "passed");
  EXPECT_CONTAINS(r.message, golden);
  EXPECT_NEAR(r.metrics.total.max_abs, 1e-3, 1e-6);
  EXPECT_FALSE(fs::exists(dir / "out"));
}

TEST(Golden, FailureWritesActualAndDiffImagesAndNamesThem) {
  const ScopedEnv no_update("SGB_UPDATE_GOLDENS", nullptr);
  const fs::path dir = test_dir();
  const std::string golden = (dir / "case.exr").string();
  write_exr(golden, golden_image());
  ImageF actual = golden_image();
  actual.at(5, 1, 2) += 1.0f;   // the largest difference: red in the false colour
  actual.at(2, 3, 0) += 0.25f;  // a quarter of it: blue
  const std::string out = (dir / "out").string();
  const GoldenResult r = compare_with_golden(actual, golden, out, "shade_test",
                                             GoldenThresholds{.max_rel_mse = 1e-4, .max_abs = 1e-2});
  EXPECT_FALSE(r.passed);
  EXPECT_FALSE(r.updated);
  const std::string actual_path = (fs::path(out) / "shade_test.actual.exr").string();
  const std::string diff_path = (fs::path(out) / "shade_test.diff.exr").string();
  const std::string png_path = (fs::path(out) / "shade_test.diff.png").string();
  EXPECT_CONTAINS(r.message, "FAILED");
  EXPECT_CONTAINS(r.message, golden);
  EXPECT_CONTAINS(r.message, actual_path);
  EXPECT_CONTAINS(r.message, diff_path);
  EXPECT_CONTAINS(r.message, png_path);
  EXPECT_CONTAINS(r.message, "max abs 1 (threshold 0.01)");
  EXPECT_CONTAINS(r.message, "(threshold 0.0001)");
  EXPECT_CONTAINS(r.message, "pixel (5, 1) channel 2");
  EXPECT_CONTAINS(r.message, "SGB_UPDATE_GOLDENS=1");
  EXPECT_EQ(list_dir(out),
            (std::vector<std::string>{"shade_test.actual.exr", "shade_test.diff.exr", "shade_test.diff.png"}));

  EXPECT_EQ(read_exr(actual_path).image.texels, actual.texels);
  const ImageF diff = read_exr(diff_path).image;
  ASSERT_EQ(diff.channels, 3u);
  EXPECT_NEAR(diff.at(5, 1, 2), 1.0f, 1e-6f);
  EXPECT_NEAR(diff.at(2, 3, 0), 0.25f, 1e-6f);
  EXPECT_EQ(diff.at(0, 0, 0), 0.0f);

  int w = 0, h = 0, c = 0;
  const std::vector<uint8_t> png = read_bytes(png_path, w, h, c);
  ASSERT_EQ(w, 8);
  ASSERT_EQ(c, 3);
  auto rgb = [&](int x, int y) { return std::vector<uint8_t>(&png[size_t(y * w + x) * 3], &png[size_t(y * w + x) * 3 + 3]); };
  EXPECT_EQ(rgb(5, 1), (std::vector<uint8_t>{255, 0, 0}));
  EXPECT_EQ(rgb(2, 3), (std::vector<uint8_t>{0, 0, 255}));
  EXPECT_EQ(rgb(0, 0), (std::vector<uint8_t>{0, 0, 0}));
}

TEST(Golden, NonFiniteActualFailsEvenWithLooseThresholds) {
  const ScopedEnv no_update("SGB_UPDATE_GOLDENS", nullptr);
  const fs::path dir = test_dir();
  const std::string golden = (dir / "case.exr").string();
  write_exr(golden, golden_image());
  ImageF actual = golden_image();
  actual.at(1, 1, 1) = kNaN;
  const GoldenResult r = compare_with_golden(actual, golden, (dir / "out").string(), "nan_test",
                                             GoldenThresholds{.max_rel_mse = 1e30, .max_abs = 1e30});
  EXPECT_FALSE(r.passed);
  EXPECT_EQ(r.metrics.non_finite, 1u);
  EXPECT_CONTAINS(r.message, "1 NaN/Inf texel values");
  int w = 0, h = 0, c = 0;
  const std::vector<uint8_t> png = read_bytes((dir / "out" / "nan_test.diff.png").string(), w, h, c);
  ASSERT_EQ(png.size(), 8u * 4u * 3u);
  EXPECT_EQ(png[(1 * 8 + 1) * 3], 255);  // white marks the NaN
  EXPECT_EQ(png[(1 * 8 + 1) * 3 + 2], 255);
}

TEST(Golden, MissingGoldenSaysHowToCreateIt) {
  const ScopedEnv update_off("SGB_UPDATE_GOLDENS", "0");  // only "1" updates
  const fs::path dir = test_dir();
  const std::string golden = (dir / "goldens" / "new_case.exr").string();
  const std::string out = (dir / "out").string();
  const GoldenResult r = compare_with_golden(golden_image(), golden, out, "new_case", GoldenThresholds{});
  EXPECT_FALSE(r.passed);
  EXPECT_FALSE(r.updated);
  EXPECT_CONTAINS(r.message, golden);
  EXPECT_CONTAINS(r.message, "does not exist");
  EXPECT_CONTAINS(r.message, "SGB_UPDATE_GOLDENS=1");
  EXPECT_CONTAINS(r.message, "look at the image");
  EXPECT_FALSE(fs::exists(golden));
  EXPECT_TRUE(fs::exists(fs::path(out) / "new_case.actual.exr"));
}

TEST(Golden, SizeMismatchFailsNamingBothSizes) {
  const ScopedEnv no_update("SGB_UPDATE_GOLDENS", nullptr);
  const fs::path dir = test_dir();
  const std::string golden = (dir / "case.exr").string();
  write_exr(golden, ramp_image(4, 4, 3));
  const GoldenResult r =
      compare_with_golden(golden_image(), golden, (dir / "out").string(), "size_case", GoldenThresholds{});
  EXPECT_FALSE(r.passed);
  EXPECT_CONTAINS(r.message, "8x4x3");
  EXPECT_CONTAINS(r.message, "4x4x3");
}

TEST(Golden, UpdateModeWritesTheGolden) {
  const ScopedEnv no_update("SGB_UPDATE_GOLDENS", nullptr);
  const fs::path dir = test_dir();
  const std::string golden = (dir / "goldens" / "nested" / "case.exr").string();
  const std::string out = (dir / "out").string();
  ImageF actual = golden_image();
  actual.at(7, 3, 2) = 1.0e6f;  // float32 keeps it
  {
    const ScopedEnv update("SGB_UPDATE_GOLDENS", "1");
    const GoldenResult r = compare_with_golden(actual, golden, out, "update_case", GoldenThresholds{});
    EXPECT_TRUE(r.passed);
    EXPECT_TRUE(r.updated);
    EXPECT_CONTAINS(r.message, golden);
    EXPECT_CONTAINS(r.message, "SGB_UPDATE_GOLDENS=1");
    EXPECT_CONTAINS(r.message, "Look at the image before committing");

    // A second update reports how far the new image is from the previous golden.
    const GoldenResult again = compare_with_golden(actual, golden, out, "update_case", GoldenThresholds{});
    EXPECT_TRUE(again.updated);
    EXPECT_CONTAINS(again.message, "against the previous golden: relMSE 0, max abs 0");

    // A non-finite image never becomes a golden.
    ImageF broken = actual;
    broken.at(0, 0, 0) = kInf;
    const GoldenResult refused = compare_with_golden(broken, golden, out, "update_case", GoldenThresholds{});
    EXPECT_FALSE(refused.passed);
    EXPECT_FALSE(refused.updated);
    EXPECT_CONTAINS(refused.message, "1 NaN or Inf");
  }
  const ExrContents written = read_exr(golden);
  EXPECT_EQ(written.image.texels, actual.texels);
  const GoldenResult check = compare_with_golden(actual, golden, out, "update_case", GoldenThresholds{});
  EXPECT_TRUE(check.passed) << check.message;
  EXPECT_FALSE(check.updated);
}

}  // namespace
}  // namespace sgb
