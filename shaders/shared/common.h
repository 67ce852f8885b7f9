#ifndef SGB_SHARED_COMMON_H
#define SGB_SHARED_COMMON_H
// Included by GLSL (through GL_GOOGLE_include_directive) and by C++. Every struct here is laid
// out by std430 rules on both sides: no bool, vec3 only before a 4-byte scalar, explicit padding;
// the C++ side checks sizes and offsets with static_assert (SGB_CHECK_SIZE, SGB_CHECK_OFFSET).

#ifdef __cplusplus
#include <cstddef>
#include <cstdint>
#include <glm/glm.hpp>
namespace sgb::gpu {
using uint = uint32_t;
using vec2 = glm::vec2;
using vec4 = glm::vec4;
using uvec2 = glm::uvec2;
using uvec4 = glm::uvec4;
using mat4 = glm::mat4;
}  // namespace sgb::gpu
#define SGB_GPU_BEGIN namespace sgb::gpu {
#define SGB_GPU_END }
#define SGB_CHECK_SIZE(T, bytes) static_assert(sizeof(T) == (bytes), #T " size differs from its std430 layout");
#define SGB_CHECK_OFFSET(T, member, bytes) \
  static_assert(offsetof(T, member) == (bytes), #T "::" #member " offset differs from its std430 layout");
#else
#define SGB_GPU_BEGIN
#define SGB_GPU_END
#define SGB_CHECK_SIZE(T, bytes)
#define SGB_CHECK_OFFSET(T, member, bytes)
#endif

#endif
