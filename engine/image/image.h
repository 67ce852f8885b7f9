#pragma once
// A host image: linear float texels, row-major, row 0 at the top, `channels` interleaved.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace sgb {

struct ImageF {
  uint32_t width = 0;
  uint32_t height = 0;
  uint32_t channels = 0;
  std::vector<float> texels;  // width * height * channels

  ImageF() = default;
  ImageF(uint32_t w, uint32_t h, uint32_t c) : width(w), height(h), channels(c), texels(size_t(w) * h * c) {}
  float& at(uint32_t x, uint32_t y, uint32_t c) { return texels[(size_t(y) * width + x) * channels + c]; }
  float at(uint32_t x, uint32_t y, uint32_t c) const { return texels[(size_t(y) * width + x) * channels + c]; }
};

// One metadata entry of an EXR header. Values are written as strings, ints or floats.
struct ImageAttribute {
  enum class Type { String, Int, Float } type = Type::String;
  std::string name;
  std::string s;
  int64_t i = 0;
  double f = 0.0;
  static ImageAttribute string(std::string n, std::string v) { return {Type::String, std::move(n), std::move(v), 0, 0.0}; }
  static ImageAttribute integer(std::string n, int64_t v) { return {Type::Int, std::move(n), {}, v, 0.0}; }
  static ImageAttribute real(std::string n, double v) { return {Type::Float, std::move(n), {}, 0, v}; }
};

}  // namespace sgb
