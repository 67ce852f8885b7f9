#pragma once
// The SPIR-V modules compiled from shaders/*.comp at build time, embedded in the binary.
#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

namespace sgb::shaders {

struct Spirv {
  const char* name;
  const uint32_t* words;
  size_t word_count;
};

std::span<const Spirv> all();
// Throws sgb::Error listing the embedded names when `name` is unknown.
const Spirv& find(std::string_view name);

}  // namespace sgb::shaders
