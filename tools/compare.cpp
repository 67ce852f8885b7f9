// compare: error metrics between a test EXR and a reference EXR (engine/image/metrics.h), per
// channel and in total, optionally inside a mask: RMSE, relMSE (epsilon 0.01), mean relative error,
// max abs error, pixel and non-finite counts. Prints a table and each file's sample-count metadata;
// optionally writes the numbers as JSON and a false-colour error image (engine/image/error_image.h)
// for people. Channels are matched by name, so the two files may store them in different orders.
// The test image may hold NaN or Inf texels: they are counted (and printed) as errors, make the
// metrics of their channels and the total infinite (null in the JSON) and show magenta in the error
// image; the reference and the mask must be finite.
// Exit codes: 0 compared; 2 bad flags or input (missing or foreign file, size mismatch, missing
// channel, non-finite reference or mask), nothing written; 3 the total relMSE is above
// --threshold-relmse (the outputs are written); 1 anything else.
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>

#include "core/error.h"
#include "image/error_image.h"
#include "image/image_io.h"
#include "image/metrics.h"
#include "tool_common.h"

namespace fs = std::filesystem;
using namespace sgb;

namespace {

constexpr int kExitOverThreshold = 3;

struct InputFile {
  std::string role;  // "test", "reference", "mask"
  std::string path;
  ExrContents exr;
};

// The test image may hold NaN or Inf: they are what compare is there to find, and compare_images
// counts them as errors (infinite metrics, magenta in the error image). The reference and the mask
// must be finite.
InputFile read_input(const std::string& role, const std::string& path) {
  ExrReadOptions options;
  options.allow_non_finite = role != "mask";
  InputFile file{role, path, read_exr(path, options)};
  if (role == "reference") {
    const std::vector<float>& texels = file.exr.image.texels;
    const auto is_bad = [](float v) { return !std::isfinite(v); };
    const auto first_bad = std::find_if(texels.begin(), texels.end(), is_bad);
    if (first_bad != texels.end()) {
      const size_t channels = file.exr.image.channels, width = file.exr.image.width;
      const size_t index = size_t(first_bad - texels.begin()), pixel = index / channels;
      throw InputError(fmt::format("the reference {} has {} NaN or Inf texel values (of {}; the first at pixel ({}, "
                                   "{}), channel '{}'); a reference must be finite. Render or fix the reference (NaN "
                                   "and Inf are accepted, and counted as errors, only in the test image)",
                                   path, std::count_if(first_bad, texels.end(), is_bad), texels.size(),
                                   pixel % width, pixel / width, file.exr.channel_names[index % channels]));
    }
  }
  return file;
}

std::optional<uint32_t> index_of(const std::vector<std::string>& names, const std::string& name) {
  const auto it = std::find(names.begin(), names.end(), name);
  if (it == names.end()) return std::nullopt;
  return uint32_t(it - names.begin());
}

uint32_t channel_index(const InputFile& file, const std::string& name, const char* flag) {
  if (const auto c = index_of(file.exr.channel_names, name)) return *c;
  throw InputError(fmt::format("{}: channel '{}' is not in the {} {} (its channels: {}); choose channels that the "
                               "file has",
                               flag, name, file.role, file.path, fmt::join(file.exr.channel_names, " ")));
}

// --channels if given (each must be in both files), else R,G,B when both have them, else every channel
// the two files share, in the test file's order.
std::vector<std::string> choose_channels(const InputFile& test, const InputFile& reference,
                                         const std::vector<std::string>& requested) {
  if (!requested.empty()) {
    for (size_t i = 0; i < requested.size(); ++i) {
      if (std::find(requested.begin(), requested.begin() + ptrdiff_t(i), requested[i]) !=
          requested.begin() + ptrdiff_t(i)) {
        throw InputError(fmt::format("--channels: channel '{}' is given twice; name each channel once", requested[i]));
      }
      channel_index(test, requested[i], "--channels");
      channel_index(reference, requested[i], "--channels");
    }
    return requested;
  }
  const auto in_both = [&](const std::string& name) {
    return index_of(test.exr.channel_names, name) && index_of(reference.exr.channel_names, name);
  };
  const std::vector<std::string> rgb = {"R", "G", "B"};
  if (std::all_of(rgb.begin(), rgb.end(), in_both)) return rgb;
  std::vector<std::string> common;
  for (const std::string& name : test.exr.channel_names)
    if (in_both(name)) common.push_back(name);
  if (common.empty()) {
    throw InputError(fmt::format("the test {} (channels: {}) and the reference {} (channels: {}) have no channel "
                                 "name in common; compare matches channels by name",
                                 test.path, fmt::join(test.exr.channel_names, " "), reference.path,
                                 fmt::join(reference.exr.channel_names, " ")));
  }
  return common;
}

// The named channels of a file, in the given order.
ImageF select_channels(const InputFile& file, const std::vector<std::string>& names, const char* flag) {
  const ImageF& source = file.exr.image;
  std::vector<uint32_t> indices;
  for (const std::string& name : names) indices.push_back(channel_index(file, name, flag));
  ImageF out(source.width, source.height, uint32_t(indices.size()));
  for (uint32_t y = 0; y < source.height; ++y)
    for (uint32_t x = 0; x < source.width; ++x)
      for (uint32_t c = 0; c < indices.size(); ++c) out.at(x, y, c) = source.at(x, y, indices[c]);
  return out;
}

void check_same_size(const InputFile& a, const InputFile& b) {
  const ImageF& x = a.exr.image;
  const ImageF& y = b.exr.image;
  if (x.width != y.width || x.height != y.height) {
    const char* hint = a.role == "mask" ? "make the mask at the images' resolution"
                                        : "render the test at the reference's resolution";
    throw InputError(fmt::format("the {} {} is {}x{} but the {} {} is {}x{}; compare needs images of the same size "
                                 "({})",
                                 a.role, a.path, x.width, x.height, b.role, b.path, y.width, y.height, hint));
  }
}

// Attributes that say how many samples went into an image ("sgbounce:spp", "sgbounce:reference:spp",
// "cycles:samples", ...): any name containing "spp" or "samples", in any case.
std::vector<const ImageAttribute*> sample_metadata(const ExrContents& exr) {
  std::vector<const ImageAttribute*> found;
  for (const ImageAttribute& a : exr.metadata) {
    std::string lower = a.name;
    std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    if (lower.find("spp") != std::string::npos || lower.find("samples") != std::string::npos) found.push_back(&a);
  }
  return found;
}

std::string attribute_text(const ImageAttribute& a) {
  switch (a.type) {
    case ImageAttribute::Type::String: return a.s;
    case ImageAttribute::Type::Int: return fmt::format("{}", a.i);
    case ImageAttribute::Type::Float: return fmt::format("{:g}", a.f);
  }
  return {};
}

nlohmann::json attribute_json(const ImageAttribute& a) {
  switch (a.type) {
    case ImageAttribute::Type::String: return a.s;
    case ImageAttribute::Type::Int: return a.i;
    case ImageAttribute::Type::Float: return a.f;
  }
  return nullptr;
}

// Infinite metrics (a non-finite test texel) become null: JSON has no infinity.
nlohmann::json metrics_json(const ChannelMetrics& m, uint64_t pixels) {
  const auto number = [](double v) -> nlohmann::json { return std::isfinite(v) ? nlohmann::json(v) : nullptr; };
  return {{"rmse", number(m.rmse)},
          {"rel_mse", number(m.rel_mse)},
          {"mean_rel_error", number(m.mean_rel_error)},
          {"max_abs", number(m.max_abs)},
          {"pixels", pixels}};
}

nlohmann::json file_json(const InputFile& file) {
  nlohmann::json metadata = nlohmann::json::object();
  for (const ImageAttribute* a : sample_metadata(file.exr)) metadata[a->name] = attribute_json(*a);
  return {{"path", file.path},
          {"width", file.exr.image.width},
          {"height", file.exr.image.height},
          {"channels", file.exr.channel_names},
          {"sample_metadata", metadata}};
}

// Like the image writers: a temporary file in the same folder, then rename, so a failure never leaves
// a half-written file under the target name.
void write_text_atomically(const std::string& path, const std::string& text) {
  const std::string temp = fmt::format("{}.tmp-{}", path, static_cast<long>(::getpid()));
  {
    std::ofstream f(temp, std::ios::binary);
    f << text;
    f.close();
    if (!f) {
      std::error_code ec;
      fs::remove(temp, ec);
      throw Error(fmt::format("cannot write '{}': writing the temporary file '{}' failed; check that the folder is "
                              "writable and the disk is not full",
                              path, temp));
    }
  }
  std::error_code ec;
  fs::rename(temp, path, ec);
  if (ec) {
    fs::remove(temp, ec);
    throw Error(fmt::format("cannot write '{}': renaming the temporary file over it failed ({})", path, ec.message()));
  }
}

void create_parent_folder(const std::string& path) {
  if (fs::path(path).has_parent_path()) fs::create_directories(fs::path(path).parent_path());
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"sgbounce image comparison: error metrics between a test EXR and a reference EXR, and a "
               "false-colour error image",
               "compare"};
  std::string test_path, reference_path, mask_path, mask_channel, error_image_path, json_path;
  std::vector<std::string> channels;
  std::string metric_name = "relative";
  std::vector<double> range;
  double threshold = 0.0;
  app.add_option("test", test_path, "the image to judge (EXR)")->required();
  app.add_option("reference", reference_path, "the reference image (EXR)")->required();
  CLI::Option* mask_option =
      app.add_option("--mask", mask_path, "compare only where the mask is > 0.5 (EXR of the same size)");
  app.add_option("--mask-channel", mask_channel, "the mask's channel (default: its first)")->needs(mask_option);
  app.add_option("--channels", channels,
                 "channels to compare, by name, e.g. R,G,B (default: R,G,B when both files have them, else every "
                 "channel they share)")
      ->delimiter(',');
  app.add_option("--error-image", error_image_path, "write a false-colour error image (PNG) with a colour bar");
  app.add_option("--metric", metric_name,
                 "error image metric: relative |x-y|/(|y|+0.01), absolute |x-y|, or signed relative (blue: test < "
                 "reference, red: test > reference)")
      ->check(CLI::IsMember({"relative", "absolute", "signed"}))
      ->capture_default_str();
  app.add_option("--range", range,
                 "error image log scale LO HI, 0 < LO < HI (default: 1e-3 1 for relative and signed; for absolute "
                 "p99/1000 p99, p99 = the errors' 99th percentile)")
      ->expected(2);
  app.add_option("--json", json_path, "also write the numbers as JSON to this file");
  CLI::Option* threshold_option =
      app.add_option("--threshold-relmse", threshold, "exit with code 3 when the total relMSE is above this value")
          ->check(CLI::NonNegativeNumber);
  app.footer(
      "Exit codes: 0 compared (and within --threshold-relmse); 3 total relMSE above --threshold-relmse (the table, "
      "JSON and error image are still written); 2 bad flags or input (missing or non-EXR file, size mismatch, "
      "missing channel, NaN/Inf in the reference or mask), nothing written; 1 other failures. NaN/Inf in the test "
      "image are counted as errors (infinite metrics, magenta in the error image).");
  app.set_version_flag("--version", SGB_VERSION);

  return tools::run(app, argc, argv, [&]() -> int {
    // 1. Check the flags' values and read the inputs: every input error comes before any output.
    if (!error_image_path.empty() && fs::path(error_image_path).extension() != ".png")
      throw InputError(fmt::format("--error-image {}: the error image must be a .png file", error_image_path));
    if (!range.empty() && !(std::isfinite(range[0]) && std::isfinite(range[1]) && range[0] > 0.0 && range[0] < range[1]))
      throw InputError(fmt::format("--range {} {}: the scale is logarithmic, so it needs 0 < LO < HI (e.g. --range "
                                   "1e-3 1)",
                                   range[0], range[1]));
    const ErrorMetric metric = parse_error_metric(metric_name);
    const InputFile test = read_input("test", test_path);
    const InputFile reference = read_input("reference", reference_path);
    check_same_size(test, reference);
    const std::vector<std::string> names = choose_channels(test, reference, channels);
    const ImageF test_image = select_channels(test, names, "--channels");
    const ImageF reference_image = select_channels(reference, names, "--channels");

    std::optional<InputFile> mask_file;
    std::optional<ImageF> mask;
    std::string mask_channel_used;
    uint64_t mask_included = 0;
    if (!mask_path.empty()) {
      mask_file = read_input("mask", mask_path);
      check_same_size(*mask_file, test);
      mask_channel_used = mask_channel.empty() ? mask_file->exr.channel_names.front() : mask_channel;
      mask = select_channels(*mask_file, {mask_channel_used}, "--mask-channel");
      mask_included = uint64_t(std::count_if(mask->texels.begin(), mask->texels.end(), [](float v) { return v > 0.5f; }));
      if (mask_included == 0) {
        throw InputError(fmt::format("--mask {}: channel '{}' is > 0.5 nowhere, so there is no pixel to compare; "
                                     "check the mask (or --mask-channel)",
                                     mask_path, mask_channel_used));
      }
    }
    const ImageF* mask_ptr = mask ? &*mask : nullptr;

    // 2. The numbers, and the error image in memory (its scale is validated here, before writing).
    const ImageMetrics metrics = compare_images(test_image, reference_image, mask_ptr);
    std::optional<ErrorImage> error_image;
    if (!error_image_path.empty()) {
      ErrorImageOptions options;
      options.metric = metric;
      if (!range.empty()) {
        options.lower = range[0];
        options.upper = range[1];
      }
      error_image = make_error_image(test_image, reference_image, mask_ptr, options);
    }

    // 3. The table.
    const uint64_t all_pixels = uint64_t(test_image.width) * test_image.height;
    fmt::print("compare: test      {} ({}x{}, channels {})\n", test.path, test.exr.image.width,
               test.exr.image.height, fmt::join(test.exr.channel_names, " "));
    fmt::print("         reference {} ({}x{}, channels {})\n", reference.path, reference.exr.image.width,
               reference.exr.image.height, fmt::join(reference.exr.channel_names, " "));
    if (mask_file) {
      fmt::print("         mask      {} (channel '{}', {} of {} pixels included)\n", mask_file->path,
                 mask_channel_used, mask_included, all_pixels);
    }
    for (const InputFile* file : {&test, &reference})
      for (const ImageAttribute* a : sample_metadata(file->exr))
        fmt::print("  {} {} = {}\n", file->role, a->name, attribute_text(*a));
    fmt::print("{:<12} {:>14} {:>14} {:>14} {:>14} {:>10}\n", "channel", "RMSE", "relMSE", "mean rel err",
               "max abs err", "pixels");
    const auto row = [&](const std::string& name, const ChannelMetrics& m) {
      fmt::print("{:<12} {:>14.6g} {:>14.6g} {:>14.6g} {:>14.6g} {:>10}\n", name, m.rmse, m.rel_mse, m.mean_rel_error,
                 m.max_abs, metrics.pixels);
    };
    for (size_t c = 0; c < names.size(); ++c) row(names[c], metrics.channels[c]);
    row("total", metrics.total);
    fmt::print("non-finite test texels: {}; relMSE and mean relative error use epsilon {}\n", metrics.non_finite,
               kRelMseEpsilon);

    // 4. The outputs.
    if (error_image) {
      create_parent_folder(error_image_path);
      write_error_image(error_image_path, *error_image);
      fmt::print("compare: wrote error image {} ({}x{}: the image, then a colour bar)\n", error_image_path,
                 error_image->width, error_image->height);
      fmt::print("  {} error, colour scale: {}; grey: outside the mask, magenta: NaN/Inf in the test image\n",
                 error_metric_name(metric), error_image->scale.describe());
    }
    const bool has_threshold = threshold_option->count() > 0;
    // Written as "not within" so that a NaN relMSE could never pass.
    const bool over_threshold = has_threshold && !(metrics.total.rel_mse <= threshold);
    if (!json_path.empty()) {
      nlohmann::json per_channel = nlohmann::json::array();
      for (size_t c = 0; c < names.size(); ++c) {
        nlohmann::json j = metrics_json(metrics.channels[c], metrics.pixels);
        j["name"] = names[c];
        per_channel.push_back(j);
      }
      nlohmann::json j = {{"test", file_json(test)},
                          {"reference", file_json(reference)},
                          {"mask", nullptr},
                          {"rel_mse_epsilon", kRelMseEpsilon},
                          {"pixels", metrics.pixels},
                          {"non_finite", metrics.non_finite},
                          {"channels", per_channel},
                          {"total", metrics_json(metrics.total, metrics.pixels)},
                          {"error_image", nullptr},
                          {"threshold_rel_mse", nullptr},
                          {"passed", !over_threshold}};
      if (mask_file) {
        j["mask"] = {{"path", mask_file->path}, {"channel", mask_channel_used}, {"pixels_included", mask_included}};
      }
      if (error_image) {
        j["error_image"] = {{"path", error_image_path},
                            {"metric", error_metric_name(metric)},
                            {"lower", error_image->scale.lower},
                            {"upper", error_image->scale.upper},
                            {"automatic_range", error_image->scale.automatic}};
      }
      if (has_threshold) j["threshold_rel_mse"] = threshold;
      create_parent_folder(json_path);
      write_text_atomically(json_path, j.dump(2) + "\n");
      fmt::print("compare: wrote {}\n", json_path);
    }
    if (has_threshold) {
      if (over_threshold) {
        fmt::print("compare: total relMSE {:.6g} is above the threshold {:.6g} (exit code {})\n", metrics.total.rel_mse,
                   threshold, kExitOverThreshold);
        return kExitOverThreshold;
      }
      fmt::print("compare: total relMSE {:.6g} is within the threshold {:.6g}\n", metrics.total.rel_mse, threshold);
    }
    return 0;
  });
}
