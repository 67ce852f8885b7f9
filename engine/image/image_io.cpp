#include "image/image_io.h"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>

#include <OpenImageIO/imageio.h>
#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <system_error>

#include "core/error.h"
#include "core/log.h"

namespace sgb {
namespace {

namespace fs = std::filesystem;

// Halves round to Inf from 65520 up (65504 is the largest finite half; values in between round down).
constexpr float kHalfOverflow = 65520.0f;
// A guard against corrupt headers: the renderer's images have a handful of channels.
constexpr int kMaxReadChannels = 64;

void check_image(const std::string& path, const ImageF& image, const char* what) {
  if (image.width == 0 || image.height == 0 || image.channels == 0) {
    throw Error(fmt::format("cannot write {} '{}': the image is {}x{} with {} channels; expected at least 1x1 "
                            "with 1 channel",
                            what, path, image.width, image.height, image.channels));
  }
  const size_t expected = size_t(image.width) * image.height * image.channels;
  if (image.texels.size() != expected) {
    throw Error(fmt::format("cannot write {} '{}': the image says {}x{}x{} = {} texel values but holds {}; "
                            "resize `texels` to width * height * channels",
                            what, path, image.width, image.height, image.channels, expected, image.texels.size()));
  }
}

// Writes go to "<target>.tmp-<pid>-<counter>" in the target's folder (so that the rename stays on one
// file system and is atomic), are flushed to disk, then renamed over the target. Until commit() the
// destructor removes the temporary file, so every failure path cleans up.
class AtomicFile {
 public:
  AtomicFile(std::string target, const char* what) : target_(std::move(target)), what_(what) {
    const fs::path parent = fs::path(target_).parent_path();
    const fs::path folder = parent.empty() ? fs::path(".") : parent;
    std::error_code ec;
    if (!fs::is_directory(folder, ec)) {
      throw Error(fmt::format("cannot write {} '{}': the folder '{}' does not exist; create it first (writers do "
                              "not create folders)",
                              what_, target_, folder.string()));
    }
    if (fs::is_directory(target_, ec)) {
      throw Error(fmt::format("cannot write {} '{}': a folder of that name exists; choose a file name", what_,
                              target_));
    }
    static std::atomic<uint64_t> counter{0};
    temp_ = fmt::format("{}.tmp-{}-{}", target_, static_cast<long>(::getpid()), counter.fetch_add(1));
  }
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  ~AtomicFile() {
    if (!committed_) {
      std::error_code ec;
      fs::remove(temp_, ec);  // best effort: the error being reported matters more
    }
  }

  const std::string& temp_path() const { return temp_; }

  [[noreturn]] void fail(const std::string& reason) const {
    throw Error(fmt::format("cannot write {} '{}': {}; check that the folder is writable and the disk is not full",
                            what_, target_, reason));
  }

  void commit() {
    // fsync before rename: otherwise a crash soon after can leave an empty file under the target name
    // on file systems that delay allocation.
    const int fd = ::open(temp_.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) fail(fmt::format("the temporary file '{}' vanished before it could be renamed", temp_));
    const int sync_result = ::fsync(fd);
    ::close(fd);
    if (sync_result != 0) fail(fmt::format("flushing the temporary file '{}' to disk failed", temp_));
    std::error_code ec;
    fs::rename(temp_, target_, ec);
    if (ec) fail(fmt::format("renaming the temporary file '{}' over it failed ({})", temp_, ec.message()));
    committed_ = true;
  }

 private:
  std::string target_;
  const char* what_;
  std::string temp_;
  bool committed_ = false;
};

std::vector<std::string> default_channel_names(uint32_t channels) {
  if (channels == 1) return {"Y"};
  static const char* const kRgba[] = {"R", "G", "B", "A"};
  std::vector<std::string> names;
  for (uint32_t c = 0; c < channels; ++c) names.push_back(c < 4 ? kRgba[c] : fmt::format("channel{}", c));
  return names;
}

int index_of(const std::vector<std::string>& names, const char* name) {
  const auto it = std::find(names.begin(), names.end(), name);
  return it == names.end() ? -1 : int(it - names.begin());
}

void write_with_oiio(AtomicFile& file, const char* format, const OIIO::ImageSpec& spec, OIIO::TypeDesc data_type,
                     const void* data) {
  auto out = OIIO::ImageOutput::create(format);
  if (!out) file.fail(fmt::format("OpenImageIO has no '{}' writer ({})", format, OIIO::geterror()));
  if (!out->open(file.temp_path(), spec)) {
    file.fail(fmt::format("opening the temporary file '{}' failed ({})", file.temp_path(), out->geterror()));
  }
  if (!out->write_image(data_type, data)) {
    const std::string error = out->geterror();
    out->close();
    file.fail(fmt::format("writing the pixels failed ({})", error));
  }
  if (!out->close()) file.fail(fmt::format("closing the file failed ({})", out->geterror()));
  out.reset();
  file.commit();
}

ImageAttribute to_attribute(const OIIO::ParamValue& p) {
  const OIIO::TypeDesc t = p.type();
  const std::string name = p.name().string();
  if (t == OIIO::TypeString) return ImageAttribute::string(name, p.get_string());
  if (t.aggregate == OIIO::TypeDesc::SCALAR && t.arraylen == 0 && p.nvalues() == 1) {
    switch (t.basetype) {
      case OIIO::TypeDesc::INT8: return ImageAttribute::integer(name, p.get<int8_t>());
      case OIIO::TypeDesc::UINT8: return ImageAttribute::integer(name, p.get<uint8_t>());
      case OIIO::TypeDesc::INT16: return ImageAttribute::integer(name, p.get<int16_t>());
      case OIIO::TypeDesc::UINT16: return ImageAttribute::integer(name, p.get<uint16_t>());
      case OIIO::TypeDesc::INT32: return ImageAttribute::integer(name, p.get<int32_t>());
      case OIIO::TypeDesc::UINT32: return ImageAttribute::integer(name, p.get<uint32_t>());
      case OIIO::TypeDesc::INT64: return ImageAttribute::integer(name, p.get<int64_t>());
      case OIIO::TypeDesc::HALF: return ImageAttribute::real(name, p.get_float());
      case OIIO::TypeDesc::FLOAT: return ImageAttribute::real(name, p.get<float>());
      case OIIO::TypeDesc::DOUBLE: return ImageAttribute::real(name, p.get<double>());
      default: break;  // UINT64 may not fit int64; other types are shown as text
    }
  }
  // Vectors, matrices, rationals, timecodes, arrays: OIIO's text form ("0, 0", "1/24", ...).
  return ImageAttribute::string(name, p.get_string(0));
}

}  // namespace

void write_exr(const std::string& path, const ImageF& image, const std::vector<ImageAttribute>& metadata,
               const ExrWriteOptions& options) {
  check_image(path, image, "EXR");
  std::vector<std::string> names =
      options.channel_names.empty() ? default_channel_names(image.channels) : options.channel_names;
  if (names.size() != image.channels) {
    throw Error(fmt::format("cannot write EXR '{}': {} channel names given for an image with {} channels; give one "
                            "name per channel or none for the defaults",
                            path, names.size(), image.channels));
  }
  for (size_t c = 0; c < names.size(); ++c) {
    if (names[c].empty()) throw Error(fmt::format("cannot write EXR '{}': channel {} has an empty name", path, c));
    if (std::find(names.begin(), names.begin() + ptrdiff_t(c), names[c]) != names.begin() + ptrdiff_t(c)) {
      throw Error(fmt::format("cannot write EXR '{}': channel name '{}' is given twice; EXR channel names must be "
                              "unique",
                              path, names[c]));
    }
  }

  OIIO::ImageSpec spec(int(image.width), int(image.height), int(image.channels),
                       options.half ? OIIO::TypeHalf : OIIO::TypeFloat);
  spec.channelnames = names;
  spec.alpha_channel = index_of(names, "A");
  spec.z_channel = index_of(names, "Z");
  for (size_t k = 0; k < metadata.size(); ++k) {
    const ImageAttribute& a = metadata[k];
    if (a.name.empty()) throw Error(fmt::format("cannot write EXR '{}': metadata entry {} has no name", path, k));
    // "compression" is fixed below; OIIO drops "oiio:" names instead of writing them.
    if (a.name == "compression" || a.name.rfind("oiio:", 0) == 0) {
      throw Error(fmt::format("cannot write EXR '{}': metadata name '{}' is reserved (write_exr always uses ZIP "
                              "compression, and 'oiio:' names are not stored); rename the entry",
                              path, a.name));
    }
    for (size_t j = 0; j < k; ++j) {
      if (metadata[j].name == a.name) {
        throw Error(fmt::format("cannot write EXR '{}': metadata name '{}' is given twice", path, a.name));
      }
    }
    switch (a.type) {
      case ImageAttribute::Type::String: spec.attribute(a.name, a.s); break;
      case ImageAttribute::Type::Int:
        if (a.i < std::numeric_limits<int32_t>::min() || a.i > std::numeric_limits<int32_t>::max()) {
          throw Error(fmt::format("cannot write EXR '{}': metadata '{}' = {} does not fit EXR's 32-bit int "
                                  "attribute; store it as a string",
                                  path, a.name, a.i));
        }
        spec.attribute(a.name, int(a.i));
        break;
      case ImageAttribute::Type::Float:
        // A double attribute, so that timings and parameters round-trip exactly.
        spec.attribute(a.name, OIIO::TypeDesc::DOUBLE, &a.f);
        break;
    }
  }
  spec.attribute("compression", "zip");

  if (options.half) {
    const auto overflow = std::count_if(image.texels.begin(), image.texels.end(),
                                        [](float v) { return std::isfinite(v) && std::fabs(v) >= kHalfOverflow; });
    if (overflow > 0) {
      log_warning(fmt::format("EXR '{}': {} finite texel values are beyond half float's range (|v| >= 65520) and are "
                              "stored as +-Inf; write float32 (ExrWriteOptions::half = false) to keep them",
                              path, overflow));
    }
  }

  AtomicFile file(path, "EXR");
  write_with_oiio(file, "openexr", spec, OIIO::TypeFloat, image.texels.data());
}

uint32_t remove_stale_temporaries(const std::string& target) {
  const fs::path parent = fs::path(target).parent_path();
  const fs::path folder = parent.empty() ? fs::path(".") : parent;
  const std::string prefix = fs::path(target).filename().string() + ".tmp-";
  uint32_t removed = 0;
  std::error_code ec;
  for (fs::directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.compare(0, prefix.size(), prefix) != 0) continue;
    // "<pid>-<counter>[.ext]": only digits up to the dash count as a process id.
    size_t i = prefix.size();
    long pid = 0;
    while (i < name.size() && name[i] >= '0' && name[i] <= '9' && pid < (1L << 40)) pid = pid * 10 + (name[i++] - '0');
    if (i == prefix.size() || i >= name.size() || name[i] != '-' || pid <= 0) continue;
    if (pid == long(::getpid())) continue;
    if (::kill(pid_t(pid), 0) == 0 || errno != ESRCH) continue;  // alive, or not ours to judge
    std::error_code rm;
    if (fs::remove(it->path(), rm)) ++removed;
  }
  return removed;
}

void write_png_preview(const std::string& path, const ImageF& image, float exposure_ev) {
  check_image(path, image, "PNG preview");
  if (!std::isfinite(exposure_ev)) {
    throw Error(fmt::format("cannot write PNG preview '{}': exposure {} EV is not finite", path, exposure_ev));
  }
  const uint32_t out_channels = image.channels == 1 ? 1 : 3;
  const float scale = std::exp2(exposure_ev);
  std::vector<uint8_t> bytes(size_t(image.width) * image.height * out_channels);
  const size_t pixels = size_t(image.width) * image.height;
  for (size_t p = 0; p < pixels; ++p) {
    for (uint32_t c = 0; c < out_channels; ++c) {
      float v = c < image.channels ? image.texels[p * image.channels + c] * scale : 0.0f;
      if (std::isnan(v)) v = 0.0f;
      v = std::clamp(v, 0.0f, 1.0f);
      // sRGB transfer curve (IEC 61966-2-1).
      const float encoded = v <= 0.0031308f ? 12.92f * v : 1.055f * std::pow(v, 1.0f / 2.4f) - 0.055f;
      bytes[p * out_channels + c] = static_cast<uint8_t>(std::lround(std::clamp(encoded, 0.0f, 1.0f) * 255.0f));
    }
  }
  OIIO::ImageSpec spec(int(image.width), int(image.height), int(out_channels), OIIO::TypeUInt8);
  spec.attribute("oiio:ColorSpace", "sRGB");
  AtomicFile file(path, "PNG preview");
  write_with_oiio(file, "png", spec, OIIO::TypeUInt8, bytes.data());
}

ExrContents read_exr(const std::string& path, uint64_t max_pixels) {
  ExrReadOptions options;
  options.max_pixels = max_pixels;
  return read_exr(path, options);
}

ExrContents read_exr(const std::string& path, const ExrReadOptions& options) {
  const uint64_t max_pixels = options.max_pixels;
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    throw InputError(fmt::format("cannot read EXR '{}': the file does not exist; check the path", path));
  }
  if (!fs::is_regular_file(path, ec)) {
    throw InputError(fmt::format("cannot read EXR '{}': it is not a regular file; expected an OpenEXR image", path));
  }
  // Naming the format keeps OIIO from trying every other reader on a file that is not an EXR.
  auto in = OIIO::ImageInput::create("openexr");
  if (!in) throw Error(fmt::format("cannot read EXR '{}': OpenImageIO has no OpenEXR reader ({})", path, OIIO::geterror()));
  OIIO::ImageSpec spec;
  if (!in->open(path, spec)) {
    throw InputError(fmt::format("cannot read EXR '{}': it is not a valid OpenEXR file ({}); expected an EXR image. "
                                 "Check that the file is not truncated and is not another format renamed .exr",
                                 path, in->geterror()));
  }
  if (std::string_view(in->format_name()) != "openexr") {
    throw Error(fmt::format("cannot read EXR '{}': OpenImageIO opened it with the '{}' reader instead of 'openexr'",
                            path, in->format_name()));
  }
  if (spec.deep) {
    throw InputError(fmt::format("cannot read EXR '{}': it is a deep image; deep EXRs are rejected (OpenEXR 3.1.5 "
                                 "has a known vulnerability in deep decoding). Flatten it first "
                                 "(oiiotool in.exr --flatten -o out.exr)",
                                 path));
  }
  if (spec.width <= 0 || spec.height <= 0 || spec.nchannels <= 0) {
    throw InputError(fmt::format("cannot read EXR '{}': the header claims {}x{} pixels with {} channels; expected "
                                 "a non-empty image. The file is probably corrupt",
                                 path, spec.width, spec.height, spec.nchannels));
  }
  const uint64_t pixels = uint64_t(spec.width) * uint64_t(spec.height);
  if (pixels > max_pixels) {
    throw InputError(fmt::format("cannot read EXR '{}': the header claims {}x{} = {} pixels, more than the limit of "
                                 "{}; a corrupt header can claim this. If the image is genuine, raise max_pixels",
                                 path, spec.width, spec.height, pixels, max_pixels));
  }
  if (spec.nchannels > kMaxReadChannels) {
    throw InputError(fmt::format("cannot read EXR '{}': the header claims {} channels, more than the limit of {}; "
                                 "the file is probably corrupt",
                                 path, spec.nchannels, kMaxReadChannels));
  }

  ExrContents contents;
  contents.image = ImageF(uint32_t(spec.width), uint32_t(spec.height), uint32_t(spec.nchannels));
  if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeFloat, contents.image.texels.data())) {
    throw InputError(fmt::format("cannot read EXR '{}': decoding the pixels failed ({}); the file is probably "
                                 "truncated or corrupt",
                                 path, in->geterror()));
  }
  in->close();

  const auto& texels = contents.image.texels;
  const auto first_bad = options.allow_non_finite
                             ? texels.end()
                             : std::find_if(texels.begin(), texels.end(), [](float v) { return !std::isfinite(v); });
  if (first_bad != texels.end()) {
    const auto bad = std::count_if(first_bad, texels.end(), [](float v) { return !std::isfinite(v); });
    const size_t index = size_t(first_bad - texels.begin());
    const size_t pixel = index / size_t(spec.nchannels);
    throw InputError(fmt::format("cannot read EXR '{}': {} of {} texel values are NaN or Inf (the first at pixel "
                                 "({}, {}), channel '{}'); expected finite values. A corrupt file decodes like "
                                 "this; if the image is genuine, fix whatever wrote it",
                                 path, bad, texels.size(), pixel % size_t(spec.width), pixel / size_t(spec.width),
                                 spec.channelnames[index % size_t(spec.nchannels)]));
  }

  contents.channel_names = spec.channelnames;
  for (const OIIO::ParamValue& p : spec.extra_attribs) contents.metadata.push_back(to_attribute(p));
  return contents;
}

}  // namespace sgb
