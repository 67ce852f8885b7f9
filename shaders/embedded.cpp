#include "embedded.h"

#include <stdexcept>
#include <string>

namespace sgb::shaders {

const Spirv& find(std::string_view name) {
  for (const Spirv& s : all()) {
    if (name == s.name) return s;
  }
  std::string known;
  for (const Spirv& s : all()) known += std::string(known.empty() ? "" : ", ") + s.name;
  // std::runtime_error rather than sgb::Error: this library sits below sgb_core. It is a
  // programming error (a pass names a shader that was not built), not bad input.
  throw std::runtime_error("no embedded shader named '" + std::string(name) + "' (embedded: " + known + ")");
}

}  // namespace sgb::shaders
