#pragma once
// Writes an already display-encoded RGBA8 image (e.g. the GPU's tonemap-preview) as an RGB PNG,
// atomically (temporary file in the same folder, then rename).
#include <cstdint>
#include <string>
#include <vector>

namespace sgb {

void write_png_srgb8(const std::string& path, uint32_t width, uint32_t height, const std::vector<uint8_t>& rgba8);

}  // namespace sgb
