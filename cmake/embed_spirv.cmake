# Writes a SPIR-V module as a C++ array of 32-bit words (SPIR-V is little-endian words).
file(READ ${INPUT} hex HEX)
string(LENGTH "${hex}" hex_length)
math(EXPR rem "${hex_length} % 8")
if(hex_length EQUAL 0 OR NOT rem EQUAL 0)
  message(FATAL_ERROR "${INPUT} is not a whole number of 32-bit words")
endif()
math(EXPR words "${hex_length} / 8")
string(REGEX REPLACE "(..)(..)(..)(..)" "0x\\4\\3\\2\\1u," body "${hex}")
string(REGEX REPLACE "(([^,]*,){8})" "\\1\n  " body "${body}")
file(WRITE ${OUTPUT} "// Generated from ${NAME}.spv by cmake/embed_spirv.cmake: do not edit.
#include <cstddef>
#include <cstdint>
namespace sgb::shaders {
extern const uint32_t ${NAME}_spv[] = {
  ${body}
};
extern const size_t ${NAME}_spv_words = ${words};
}  // namespace sgb::shaders
")
