#include "image/environment_map.h"

#include <OpenImageIO/imageio.h>
#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <system_error>

#include "core/error.h"
#include "core/log.h"

namespace sgb {
namespace {

namespace fs = std::filesystem;

struct MapFormat {
  const char* oiio_name;  // the only reader OIIO may use
  const char* description;
};

MapFormat format_for_extension(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  if (ext == ".hdr") return {"hdr", "Radiance HDR (RGBE)"};
  if (ext == ".exr") return {"openexr", "OpenEXR"};
  throw InputError(fmt::format("cannot load environment map '{}': the extension is '{}'; only Radiance .hdr and "
                               "OpenEXR .exr equirectangular maps are accepted. Convert the map to one of them "
                               "(e.g. oiiotool map.tif -o map.exr)",
                               path, fs::path(path).extension().string()));
}

std::string join(const std::vector<std::string>& names) {
  std::string s;
  for (const std::string& n : names) s += (s.empty() ? "" : ", ") + n;
  return s;
}

}  // namespace

EnvironmentMap load_environment_map(const std::string& path, const EnvironmentMapLimits& limits) {
  const MapFormat format = format_for_extension(path);
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) {
    throw InputError(fmt::format("cannot load environment map '{}': {}; check the path", path,
                                 fs::exists(path, ec) ? "it is not a regular file" : "the file does not exist"));
  }

  // Open with the reader the extension names, never OIIO's try-every-format fallback: a file whose
  // contents do not match its extension is an error, not something to guess about.
  auto in = OIIO::ImageInput::create(format.oiio_name);
  if (!in) {
    throw Error(fmt::format("cannot load environment map '{}': OpenImageIO has no '{}' reader ({})", path,
                            format.oiio_name, OIIO::geterror()));
  }
  OIIO::ImageSpec spec;
  if (!in->open(path, spec)) {
    throw InputError(fmt::format("cannot load environment map '{}': the extension says {} but the file is not a "
                                 "valid {} file ({}). Check that the contents match the extension (a file renamed "
                                 "from another format is rejected) and that it is not truncated",
                                 path, format.description, format.description, in->geterror()));
  }
  if (std::string_view(in->format_name()) != format.oiio_name) {
    throw Error(fmt::format("cannot load environment map '{}': OpenImageIO opened it with the '{}' reader instead "
                            "of '{}'",
                            path, in->format_name(), format.oiio_name));
  }
  if (spec.deep) {
    throw InputError(fmt::format("cannot load environment map '{}': it is a deep EXR; deep images are rejected "
                                 "(OpenEXR 3.1.5 has a known vulnerability in deep decoding). Flatten it first "
                                 "(oiiotool in.exr --flatten -o out.exr)",
                                 path));
  }
  if (spec.width <= 0 || spec.height <= 0 || uint64_t(spec.width) > limits.max_width ||
      uint64_t(spec.height) > limits.max_height) {
    throw InputError(fmt::format("cannot load environment map '{}': it is {}x{}; expected between 1x1 and {}x{}. A "
                                 "corrupt header can claim this; if the map is genuine, downsample it or raise the "
                                 "limits",
                                 path, spec.width, spec.height, limits.max_width, limits.max_height));
  }
  if (spec.nchannels < 3) {
    throw InputError(fmt::format("cannot load environment map '{}': it has {} channel(s) ({}); expected RGB (3 "
                                 "channels, or 4 with alpha, which is dropped). Convert it to RGB",
                                 path, spec.nchannels, join(spec.channelnames)));
  }
  // OIIO puts R, G, B first when they exist; anything else (XYZ, a layered EXR) is not radiance in RGB.
  const std::vector<std::string> first3(spec.channelnames.begin(), spec.channelnames.begin() + 3);
  if (first3 != std::vector<std::string>{"R", "G", "B"}) {
    throw InputError(fmt::format("cannot load environment map '{}': its channels are {}; expected R, G, B (and "
                                 "optionally A). Rename or convert the channels",
                                 path, join(spec.channelnames)));
  }

  EnvironmentMap map;
  map.path = path;
  map.radiance = ImageF(uint32_t(spec.width), uint32_t(spec.height), 3);
  if (!in->read_image(0, 0, 0, 3, OIIO::TypeFloat, map.radiance.texels.data())) {
    throw InputError(fmt::format("cannot load environment map '{}': decoding the pixels failed ({}); the file is "
                                 "probably truncated or corrupt",
                                 path, in->geterror()));
  }
  in->close();

  uint64_t non_finite = 0;
  uint64_t negative = 0;
  for (float& v : map.radiance.texels) {
    if (!std::isfinite(v)) {
      ++non_finite;
      v = 0.0f;
    } else if (v < 0.0f) {
      ++negative;
      v = 0.0f;
    }
  }
  map.replaced_texels = non_finite + negative;
  if (map.replaced_texels > 0) {
    log_warning(fmt::format("environment map '{}': set {} texel values to 0 ({} NaN or Inf, {} negative) of {}; "
                            "radiance must be finite and non-negative. Check how the map was made",
                            path, map.replaced_texels, non_finite, negative, map.radiance.texels.size()));
  }
  return map;
}

EquirectUV direction_to_equirect(double dx, double dy, double dz) {
  const double length = std::sqrt(dx * dx + dy * dy + dz * dz);
  if (length > 0.0) {
    dx /= length;
    dy /= length;
    dz /= length;
  }
  double u = std::atan2(dx, -dz) / (2.0 * std::numbers::pi);
  u -= std::floor(u);
  if (u >= 1.0) u = 0.0;  // -tiny / 2pi + 1 rounds to 1
  const double v = std::acos(std::clamp(dy, -1.0, 1.0)) / std::numbers::pi;
  return {u, v};
}

void equirect_to_direction(double u, double v, double& dx, double& dy, double& dz) {
  const double phi = 2.0 * std::numbers::pi * u;
  const double theta = std::numbers::pi * v;
  const double sin_theta = std::sin(theta);
  dx = sin_theta * std::sin(phi);
  dy = std::cos(theta);
  dz = -sin_theta * std::cos(phi);
}

}  // namespace sgb
