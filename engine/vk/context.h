#pragma once
// The Vulkan instance and device: selection (a GPU when there is one, lavapipe otherwise,
// overridable by option or by SGB_DEVICE=gpu|cpu|auto|<name substring>), the compute queue, the
// validation layer with a debug-utils messenger that counts every message, and debug labels.
#include <vulkan/vulkan.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace sgb::vk {

enum class DevicePreference { Auto, Gpu, Cpu };

struct ContextOptions {
  // Auto: a discrete or integrated GPU if present, else a CPU device (lavapipe).
  DevicePreference device = DevicePreference::Auto;
  // If non-empty, the device whose name contains this substring (case-insensitive).
  std::string device_name;
  // When true, SGB_DEVICE in the environment overrides `device`/`device_name`.
  bool allow_environment_override = true;
  // Validation layer + debug-utils messenger; default on in debug builds.
#ifdef NDEBUG
  bool validation = false;
#else
  bool validation = true;
#endif
  // Synchronization validation (slow: about 8x on lavapipe, PLATFORM.md): small tests only.
  bool synchronization_validation = false;
};

struct DeviceInfo {
  std::string name;
  VkPhysicalDeviceType type = VK_PHYSICAL_DEVICE_TYPE_OTHER;
  uint32_t api_version = 0;
  std::string driver;
};
const char* to_string(VkPhysicalDeviceType type);

struct ValidationMessage {
  VkDebugUtilsMessageSeverityFlagBitsEXT severity;
  std::string id_name;
  std::string text;
};

class Context {
 public:
  explicit Context(const ContextOptions& options = {});
  ~Context();
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  VkInstance instance() const { return instance_; }
  VkPhysicalDevice physical_device() const { return physical_device_; }
  VkDevice device() const { return device_; }
  VkQueue queue() const { return queue_; }
  uint32_t queue_family() const { return queue_family_; }
  const VkPhysicalDeviceProperties& properties() const { return properties_; }
  const VkPhysicalDeviceMemoryProperties& memory_properties() const { return memory_properties_; }
  // Size of the largest device-local memory heap (what big transient resources are budgeted against).
  uint64_t largest_device_local_heap_bytes() const {
    uint64_t largest = 0;
    for (uint32_t i = 0; i < memory_properties_.memoryHeapCount; ++i)
      if ((memory_properties_.memoryHeaps[i].flags & VK_MEMORY_HEAP_DEVICE_LOCAL_BIT) && memory_properties_.memoryHeaps[i].size > largest)
        largest = memory_properties_.memoryHeaps[i].size;
    return largest;
  }
  const DeviceInfo& device_info() const { return device_info_; }
  bool is_cpu_device() const { return device_info_.type == VK_PHYSICAL_DEVICE_TYPE_CPU; }
  // Nanoseconds per timestamp tick, and whether the compute queue supports timestamps.
  double timestamp_period_ns() const { return properties_.limits.timestampPeriod; }
  bool timestamps_supported() const { return timestamp_valid_bits_ > 0; }
  uint64_t timestamp_mask() const;

  // Validation messages seen since creation (or since the last clear). Every message counts:
  // tests fail on any.
  bool validation_enabled() const { return validation_enabled_; }
  size_t validation_message_count() const;
  std::vector<ValidationMessage> validation_messages() const;
  void clear_validation_messages();

  // Debug labels (no-ops when VK_EXT_debug_utils is missing).
  void begin_label(VkCommandBuffer cmd, const char* name) const;
  void end_label(VkCommandBuffer cmd) const;
  void set_object_name(VkObjectType type, uint64_t handle, const char* name) const;

  // All physical devices the loader reports, for error messages and --list-devices.
  static std::vector<DeviceInfo> enumerate_devices();

 private:
  static VKAPI_ATTR VkBool32 VKAPI_CALL on_message(VkDebugUtilsMessageSeverityFlagBitsEXT severity,
                                                   VkDebugUtilsMessageTypeFlagsEXT types,
                                                   const VkDebugUtilsMessengerCallbackDataEXT* data,
                                                   void* user);
  void create_instance(const ContextOptions& options);
  void select_device(const ContextOptions& options);
  void create_device();

  VkInstance instance_ = VK_NULL_HANDLE;
  VkDebugUtilsMessengerEXT messenger_ = VK_NULL_HANDLE;
  VkPhysicalDevice physical_device_ = VK_NULL_HANDLE;
  VkDevice device_ = VK_NULL_HANDLE;
  VkQueue queue_ = VK_NULL_HANDLE;
  uint32_t queue_family_ = 0;
  uint32_t timestamp_valid_bits_ = 0;
  VkPhysicalDeviceProperties properties_{};
  VkPhysicalDeviceMemoryProperties memory_properties_{};
  DeviceInfo device_info_;
  bool validation_enabled_ = false;
  bool debug_utils_ = false;

  mutable std::mutex messages_mutex_;
  std::vector<ValidationMessage> messages_;

  PFN_vkCreateDebugUtilsMessengerEXT create_messenger_ = nullptr;
  PFN_vkDestroyDebugUtilsMessengerEXT destroy_messenger_ = nullptr;
  PFN_vkCmdBeginDebugUtilsLabelEXT cmd_begin_label_ = nullptr;
  PFN_vkCmdEndDebugUtilsLabelEXT cmd_end_label_ = nullptr;
  PFN_vkSetDebugUtilsObjectNameEXT set_object_name_ = nullptr;
};

}  // namespace sgb::vk
