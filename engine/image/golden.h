#pragma once
// Golden-image comparison for tests. A golden is an EXR in the repository; a test renders an
// image and compares it with relMSE and max-abs thresholds chosen per test. On failure the
// actual image and a diff image (|actual - golden| per channel, EXR, plus a false-colour PNG) are
// written to the output folder and the result's message names them. Goldens are only rewritten
// when the environment variable SGB_UPDATE_GOLDENS=1 is set (then the test passes and says so;
// a person looks at the new image before committing it). A missing or unreadable golden fails, with
// the actual image written to the output folder; update mode refuses to write a non-finite image.
// Test names are made file-name safe (characters outside [A-Za-z0-9._-] become '_').
#include <string>

#include "image/image.h"
#include "image/metrics.h"

namespace sgb {

struct GoldenThresholds {
  double max_rel_mse = 1e-4;
  double max_abs = 1e-2;
};

struct GoldenResult {
  bool passed = false;
  bool updated = false;  // the golden was (re)written because SGB_UPDATE_GOLDENS=1
  ImageMetrics metrics;
  std::string message;   // what was compared, the numbers, thresholds, and files written
};

GoldenResult compare_with_golden(const ImageF& actual, const std::string& golden_path,
                                 const std::string& output_dir, const std::string& test_name,
                                 const GoldenThresholds& thresholds);

}  // namespace sgb
