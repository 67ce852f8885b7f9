#pragma once
// Every VkResult is checked; a failure throws sgb::Error naming the call, the result and where.
#include <vulkan/vulkan.h>

#include <string>

#include "core/error.h"

namespace sgb::vk {

const char* to_string(VkResult result);

[[noreturn]] void throw_vk_error(VkResult result, const char* call, const char* file, int line);

}  // namespace sgb::vk

#define SGB_VK_CHECK(call)                                                  \
  do {                                                                      \
    VkResult sgb_vk_result_ = (call);                                       \
    if (sgb_vk_result_ != VK_SUCCESS)                                       \
      ::sgb::vk::throw_vk_error(sgb_vk_result_, #call, __FILE__, __LINE__); \
  } while (0)
