#include "image/png_srgb8.h"

#include <fmt/format.h>
#include <unistd.h>

#include <OpenImageIO/imageio.h>
#include <atomic>
#include <filesystem>

#include "core/error.h"

namespace sgb {

void write_png_srgb8(const std::string& path, uint32_t width, uint32_t height, const std::vector<uint8_t>& rgba8) {
  if (rgba8.size() != size_t(width) * height * 4)
    throw Error(fmt::format("{}: {} bytes given for a {}x{} RGBA8 image", path, rgba8.size(), width, height));
  static std::atomic<uint32_t> counter{0};
  const std::string tmp = fmt::format("{}.tmp-{}-{}.png", path, getpid(), counter++);
  auto out = OIIO::ImageOutput::create("png");
  if (!out) throw Error(fmt::format("{}: OpenImageIO has no PNG writer", path));
  OIIO::ImageSpec spec(int(width), int(height), 3, OIIO::TypeDesc::UINT8);
  spec.attribute("oiio:ColorSpace", "sRGB");
  bool ok = out->open(tmp, spec);
  if (ok) {
    // Drop alpha: the preview is opaque.
    ok = out->write_image(OIIO::TypeDesc::UINT8, rgba8.data(), 4, OIIO::AutoStride, OIIO::AutoStride);
    ok = out->close() && ok;
  }
  std::error_code ec;
  if (!ok) {
    std::string why = out->geterror();
    std::filesystem::remove(tmp, ec);
    throw Error(fmt::format("{}: cannot write the PNG preview: {} (is the folder there and writable?)", path, why));
  }
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::filesystem::remove(tmp, ec);
    throw Error(fmt::format("{}: cannot move the finished PNG into place: {}", path, ec.message()));
  }
}

}  // namespace sgb
