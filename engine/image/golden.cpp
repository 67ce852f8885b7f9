#include "image/golden.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <system_error>

#include "core/error.h"
#include "image/image_io.h"

namespace sgb {
namespace {

namespace fs = std::filesystem;

bool update_requested() {
  const char* value = std::getenv("SGB_UPDATE_GOLDENS");
  return value && std::string_view(value) == "1";
}

// Test names become file names: keep them to one safe path component.
std::string file_stem(const std::string& test_name) {
  std::string stem = test_name.empty() ? std::string("unnamed") : test_name;
  for (char& c : stem) {
    const bool safe = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' ||
                      c == '-' || c == '_';
    if (!safe) c = '_';
  }
  if (stem[0] == '.') stem[0] = '_';
  return stem;
}

std::string describe(const ImageF& image) {
  return fmt::format("{}x{}x{}", image.width, image.height, image.channels);
}

// False colour for people: black -> blue -> green -> yellow -> red as t goes 0 -> 1.
void ramp(double t, float rgb[3]) {
  static const float kStops[5][3] = {{0, 0, 0}, {0, 0, 1}, {0, 1, 0}, {1, 1, 0}, {1, 0, 0}};
  t = std::clamp(t, 0.0, 1.0) * 4.0;
  const int i = std::min(int(t), 3);
  const float f = float(t - i);
  for (int c = 0; c < 3; ++c) rgb[c] = kStops[i][c] + f * (kStops[i + 1][c] - kStops[i][c]);
}

struct DiffFiles {
  std::string actual, diff, diff_png;
};

// Writes the failure evidence; returns what was written or, when that fails, why (the comparison's
// verdict stands either way).
std::string write_failure_files(const ImageF& actual, const ImageF* golden, const std::string& output_dir,
                                const std::string& stem) {
  std::error_code ec;
  fs::create_directories(output_dir, ec);
  if (ec) return fmt::format("could not create the output folder '{}' ({})", output_dir, ec.message());
  const DiffFiles files{(fs::path(output_dir) / (stem + ".actual.exr")).string(),
                        (fs::path(output_dir) / (stem + ".diff.exr")).string(),
                        (fs::path(output_dir) / (stem + ".diff.png")).string()};
  try {
    write_exr(files.actual, actual);
    if (!golden) return fmt::format("wrote actual {}", files.actual);

    ImageF diff(actual.width, actual.height, actual.channels);
    ImageF colour(actual.width, actual.height, 3);
    std::vector<double> pixel_max(size_t(actual.width) * actual.height, 0.0);
    double largest = 0.0;
    for (size_t p = 0; p < pixel_max.size(); ++p) {
      for (uint32_t c = 0; c < actual.channels; ++c) {
        const size_t i = p * actual.channels + c;
        const float x = actual.texels[i];
        const float d = std::isfinite(x) ? std::fabs(x - golden->texels[i]) : std::numeric_limits<float>::infinity();
        diff.texels[i] = d;
        pixel_max[p] = std::max(pixel_max[p], double(d));
      }
      if (std::isfinite(pixel_max[p])) largest = std::max(largest, pixel_max[p]);
    }
    for (size_t p = 0; p < pixel_max.size(); ++p) {
      float* rgb = &colour.texels[p * 3];
      if (!std::isfinite(pixel_max[p])) {
        rgb[0] = rgb[1] = rgb[2] = 1.0f;  // NaN/Inf in the actual image: white, off the ramp
      } else {
        ramp(largest > 0.0 ? pixel_max[p] / largest : 0.0, rgb);
      }
    }
    write_exr(files.diff, diff);
    write_png_preview(files.diff_png, colour);
    return fmt::format("wrote actual {}, |actual - golden| {}, false-colour diff {} (black 0 -> blue -> green -> "
                       "yellow -> red {:.6g}, white = NaN/Inf)",
                       files.actual, files.diff, files.diff_png, largest);
  } catch (const Error& e) {
    return fmt::format("could not write the failure images ({})", e.what());
  }
}

// Where the largest difference is, so that a person knows where to look.
std::string largest_difference(const ImageF& actual, const ImageF& golden) {
  size_t worst = 0;
  double worst_value = -1.0;
  for (size_t i = 0; i < actual.texels.size(); ++i) {
    const double x = actual.texels[i];
    const double d = std::isfinite(x) ? std::fabs(x - golden.texels[i]) : std::numeric_limits<double>::infinity();
    if (d > worst_value) {
      worst_value = d;
      worst = i;
    }
  }
  const size_t pixel = worst / actual.channels;
  return fmt::format("largest difference at pixel ({}, {}) channel {}: actual {:.6g}, golden {:.6g}",
                     pixel % actual.width, pixel / actual.width, worst % actual.channels, actual.texels[worst],
                     golden.texels[worst]);
}

}  // namespace

GoldenResult compare_with_golden(const ImageF& actual, const std::string& golden_path, const std::string& output_dir,
                                 const std::string& test_name, const GoldenThresholds& thresholds) {
  GoldenResult result;
  const std::string stem = file_stem(test_name);
  std::error_code ec;

  if (update_requested()) {
    const auto bad = std::count_if(actual.texels.begin(), actual.texels.end(), [](float v) { return !std::isfinite(v); });
    if (bad > 0) {
      const std::string files = write_failure_files(actual, nullptr, output_dir, stem);
      result.message = fmt::format("golden test {}: FAILED: SGB_UPDATE_GOLDENS=1 but the actual image has {} NaN or "
                                   "Inf texel values, so '{}' was not rewritten (a golden must be finite); {}. Fix "
                                   "the render first",
                                   test_name, bad, golden_path, files);
      return result;
    }
    std::string previous;
    if (fs::exists(golden_path, ec)) {
      try {
        const ExrContents old = read_exr(golden_path);
        if (old.image.width == actual.width && old.image.height == actual.height &&
            old.image.channels == actual.channels) {
          const ImageMetrics m = compare_images(actual, old.image);
          previous = fmt::format("; against the previous golden: relMSE {:.6g}, max abs {:.6g}, {} NaN/Inf",
                                 m.total.rel_mse, m.total.max_abs, m.non_finite);
        } else {
          previous = fmt::format("; the previous golden was {}", describe(old.image));
        }
      } catch (const Error& e) {
        previous = fmt::format("; the previous golden could not be read ({})", e.what());
      }
    }
    const fs::path folder = fs::path(golden_path).parent_path();
    if (!folder.empty()) {
      fs::create_directories(folder, ec);
      if (ec) {
        throw Error(fmt::format("golden test {}: cannot create the folder '{}' for golden '{}' ({})", test_name,
                                folder.string(), golden_path, ec.message()));
      }
    }
    write_exr(golden_path, actual);
    result.passed = true;
    result.updated = true;
    result.message = fmt::format("golden test {}: UPDATED golden '{}' ({}) because SGB_UPDATE_GOLDENS=1{}. Look at the "
                                 "image before committing it",
                                 test_name, golden_path, describe(actual), previous);
    return result;
  }

  const std::string how_to_update = fmt::format(
      "If the change is intended, rerun with SGB_UPDATE_GOLDENS=1 to rewrite '{}' and look at the image before "
      "committing it",
      golden_path);
  if (!fs::exists(golden_path, ec)) {
    const std::string files = write_failure_files(actual, nullptr, output_dir, stem);
    result.message = fmt::format("golden test {}: FAILED: the golden image '{}' does not exist; {}. To create it, "
                                 "run the test with SGB_UPDATE_GOLDENS=1, look at the image, and commit it",
                                 test_name, golden_path, files);
    return result;
  }

  ExrContents golden;
  try {
    golden = read_exr(golden_path);
  } catch (const Error& e) {
    const std::string files = write_failure_files(actual, nullptr, output_dir, stem);
    result.message = fmt::format("golden test {}: FAILED: the golden image could not be read: {}; {}. {}", test_name,
                                 e.what(), files, how_to_update);
    return result;
  }
  if (golden.image.width != actual.width || golden.image.height != actual.height ||
      golden.image.channels != actual.channels) {
    const std::string files = write_failure_files(actual, nullptr, output_dir, stem);
    result.message = fmt::format("golden test {}: FAILED: the actual image is {} but the golden '{}' is {} "
                                 "(width x height x channels); {}. {}",
                                 test_name, describe(actual), golden_path, describe(golden.image), files,
                                 how_to_update);
    return result;
  }

  result.metrics = compare_images(actual, golden.image);
  const ChannelMetrics& total = result.metrics.total;
  const std::string numbers =
      fmt::format("relMSE {:.6g} (threshold {:.6g}), max abs {:.6g} (threshold {:.6g}), {} NaN/Inf texel values, "
                  "RMSE {:.6g}, {} pixels",
                  total.rel_mse, thresholds.max_rel_mse, total.max_abs, thresholds.max_abs, result.metrics.non_finite,
                  total.rmse, result.metrics.pixels);
  result.passed = result.metrics.non_finite == 0 && total.rel_mse <= thresholds.max_rel_mse &&
                  total.max_abs <= thresholds.max_abs;
  if (result.passed) {
    result.message = fmt::format("golden test {}: passed against '{}': {}", test_name, golden_path, numbers);
    return result;
  }
  const std::string files = write_failure_files(actual, &golden.image, output_dir, stem);
  result.message = fmt::format("golden test {}: FAILED against '{}': {}; {}; {}. {}", test_name, golden_path, numbers,
                               largest_difference(actual, golden.image), files, how_to_update);
  return result;
}

}  // namespace sgb
