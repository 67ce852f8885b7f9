#include "vk/context.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <cstring>

#include "core/log.h"
#include "vk/check.h"

namespace sgb::vk {

const char* to_string(VkResult r) {
  switch (r) {
#define SGB_CASE(x) \
  case x:           \
    return #x;
    SGB_CASE(VK_SUCCESS)
    SGB_CASE(VK_NOT_READY)
    SGB_CASE(VK_TIMEOUT)
    SGB_CASE(VK_INCOMPLETE)
    SGB_CASE(VK_ERROR_OUT_OF_HOST_MEMORY)
    SGB_CASE(VK_ERROR_OUT_OF_DEVICE_MEMORY)
    SGB_CASE(VK_ERROR_INITIALIZATION_FAILED)
    SGB_CASE(VK_ERROR_DEVICE_LOST)
    SGB_CASE(VK_ERROR_MEMORY_MAP_FAILED)
    SGB_CASE(VK_ERROR_LAYER_NOT_PRESENT)
    SGB_CASE(VK_ERROR_EXTENSION_NOT_PRESENT)
    SGB_CASE(VK_ERROR_FEATURE_NOT_PRESENT)
    SGB_CASE(VK_ERROR_INCOMPATIBLE_DRIVER)
    SGB_CASE(VK_ERROR_TOO_MANY_OBJECTS)
    SGB_CASE(VK_ERROR_FORMAT_NOT_SUPPORTED)
    SGB_CASE(VK_ERROR_FRAGMENTED_POOL)
    SGB_CASE(VK_ERROR_OUT_OF_POOL_MEMORY)
    SGB_CASE(VK_ERROR_UNKNOWN)
#undef SGB_CASE
    default:
      return "VkResult(unknown)";
  }
}

void throw_vk_error(VkResult result, const char* call, const char* file, int line) {
  std::string hint;
  if (result == VK_ERROR_OUT_OF_DEVICE_MEMORY || result == VK_ERROR_OUT_OF_HOST_MEMORY)
    hint = " (reduce the image size or the bake batch size)";
  if (result == VK_ERROR_INCOMPATIBLE_DRIVER)
    hint = " (no Vulkan 1.3 driver: install mesa-vulkan-drivers, or run tools/scripts/setup.sh)";
  throw Error(fmt::format("Vulkan call failed: {} returned {} at {}:{}{}", call, to_string(result), file, line, hint));
}

const char* to_string(VkPhysicalDeviceType type) {
  switch (type) {
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU:
      return "discrete GPU";
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU:
      return "integrated GPU";
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU:
      return "virtual GPU";
    case VK_PHYSICAL_DEVICE_TYPE_CPU:
      return "CPU";
    default:
      return "other";
  }
}

namespace {

constexpr const char* kValidationLayer = "VK_LAYER_KHRONOS_validation";

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  return s;
}

bool has_instance_layer(const char* name) {
  uint32_t count = 0;
  SGB_VK_CHECK(vkEnumerateInstanceLayerProperties(&count, nullptr));
  std::vector<VkLayerProperties> layers(count);
  SGB_VK_CHECK(vkEnumerateInstanceLayerProperties(&count, layers.data()));
  return std::any_of(layers.begin(), layers.end(), [&](const VkLayerProperties& l) { return std::strcmp(l.layerName, name) == 0; });
}

bool has_instance_extension(const char* name) {
  uint32_t count = 0;
  SGB_VK_CHECK(vkEnumerateInstanceExtensionProperties(nullptr, &count, nullptr));
  std::vector<VkExtensionProperties> exts(count);
  SGB_VK_CHECK(vkEnumerateInstanceExtensionProperties(nullptr, &count, exts.data()));
  return std::any_of(exts.begin(), exts.end(), [&](const VkExtensionProperties& e) { return std::strcmp(e.extensionName, name) == 0; });
}

DeviceInfo describe(VkPhysicalDevice pd) {
  VkPhysicalDeviceDriverProperties driver{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_DRIVER_PROPERTIES};
  VkPhysicalDeviceProperties2 props{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2, &driver};
  vkGetPhysicalDeviceProperties2(pd, &props);
  DeviceInfo info;
  info.name = props.properties.deviceName;
  info.type = props.properties.deviceType;
  info.api_version = props.properties.apiVersion;
  info.driver = std::string(driver.driverName) + " " + driver.driverInfo;
  return info;
}

std::string describe_list(const std::vector<DeviceInfo>& devices) {
  if (devices.empty()) return "  (none: is a Vulkan driver installed? tools/scripts/setup.sh installs lavapipe)\n";
  std::string s;
  for (size_t i = 0; i < devices.size(); ++i) {
    const DeviceInfo& d = devices[i];
    s += fmt::format("  [{}] {} ({}, Vulkan {}.{}, {})\n", i, d.name, to_string(d.type), VK_API_VERSION_MAJOR(d.api_version),
                     VK_API_VERSION_MINOR(d.api_version), d.driver);
  }
  return s;
}

bool is_gpu(VkPhysicalDeviceType t) {
  return t == VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU || t == VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU ||
         t == VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU;
}

int gpu_rank(VkPhysicalDeviceType t) {
  switch (t) {
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU:
      return 0;
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU:
      return 1;
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU:
      return 2;
    default:
      return 3;
  }
}

}  // namespace

VKAPI_ATTR VkBool32 VKAPI_CALL Context::on_message(VkDebugUtilsMessageSeverityFlagBitsEXT severity,
                                                   VkDebugUtilsMessageTypeFlagsEXT,
                                                   const VkDebugUtilsMessengerCallbackDataEXT* data, void* user) {
  auto* self = static_cast<Context*>(user);
  ValidationMessage m{severity, data->pMessageIdName ? data->pMessageIdName : "", data->pMessage ? data->pMessage : ""};
  log_warning(fmt::format("vulkan validation ({}): {}",
                          severity >= VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT ? "error" : "warning", m.text));
  std::lock_guard lock(self->messages_mutex_);
  self->messages_.push_back(std::move(m));
  return VK_FALSE;
}

Context::Context(const ContextOptions& options) {
  try {
    create_instance(options);
    select_device(options);
    create_device();
  } catch (...) {
    if (device_) vkDestroyDevice(device_, nullptr);
    if (messenger_) destroy_messenger_(instance_, messenger_, nullptr);
    if (instance_) vkDestroyInstance(instance_, nullptr);
    throw;
  }
}

Context::~Context() {
  if (device_) {
    vkDeviceWaitIdle(device_);
    vkDestroyDevice(device_, nullptr);
  }
  if (messenger_) destroy_messenger_(instance_, messenger_, nullptr);
  if (instance_) vkDestroyInstance(instance_, nullptr);
}

void Context::create_instance(const ContextOptions& options) {
  uint32_t loader_version = 0;
  SGB_VK_CHECK(vkEnumerateInstanceVersion(&loader_version));
  if (loader_version < VK_API_VERSION_1_3)
    throw Error(fmt::format("the Vulkan loader supports version {}.{}, sgbounce needs 1.3 (Debian 12's libvulkan1 has it)",
                            VK_API_VERSION_MAJOR(loader_version), VK_API_VERSION_MINOR(loader_version)));

  std::vector<const char*> layers;
  std::vector<const char*> extensions;
  debug_utils_ = has_instance_extension(VK_EXT_DEBUG_UTILS_EXTENSION_NAME);
  if (debug_utils_) extensions.push_back(VK_EXT_DEBUG_UTILS_EXTENSION_NAME);
  if (options.validation) {
    if (!has_instance_layer(kValidationLayer))
      throw Error(std::string("the validation layer ") + kValidationLayer +
                  " was requested but is not installed (apt-get install vulkan-validationlayers, or run "
                  "tools/scripts/setup.sh)");
    if (!debug_utils_) throw Error("validation needs VK_EXT_debug_utils, which this Vulkan loader does not offer");
    layers.push_back(kValidationLayer);
    validation_enabled_ = true;
  }

  VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
  app.pApplicationName = "sgbounce";
  app.applicationVersion = VK_MAKE_API_VERSION(0, 0, 1, 0);
  app.pEngineName = "sgbounce";
  app.apiVersion = VK_API_VERSION_1_3;

  // The messenger is chained into VkInstanceCreateInfo so that instance creation and destruction
  // are covered too (PLATFORM.md: the environment-variable route only logs).
  VkDebugUtilsMessengerCreateInfoEXT messenger_info{VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT};
  messenger_info.messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT;
  messenger_info.messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
                               VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT;
  messenger_info.pfnUserCallback = &Context::on_message;
  messenger_info.pUserData = this;

  VkValidationFeatureEnableEXT sync_feature = VK_VALIDATION_FEATURE_ENABLE_SYNCHRONIZATION_VALIDATION_EXT;
  VkValidationFeaturesEXT features{VK_STRUCTURE_TYPE_VALIDATION_FEATURES_EXT};
  features.enabledValidationFeatureCount = 1;
  features.pEnabledValidationFeatures = &sync_feature;

  VkInstanceCreateInfo info{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
  info.pApplicationInfo = &app;
  info.enabledLayerCount = uint32_t(layers.size());
  info.ppEnabledLayerNames = layers.data();
  info.enabledExtensionCount = uint32_t(extensions.size());
  info.ppEnabledExtensionNames = extensions.data();
  if (validation_enabled_) {
    info.pNext = &messenger_info;
    if (options.synchronization_validation) messenger_info.pNext = &features;
  }
  SGB_VK_CHECK(vkCreateInstance(&info, nullptr, &instance_));

  if (debug_utils_) {
    auto load = [&](const char* name) { return vkGetInstanceProcAddr(instance_, name); };
    create_messenger_ = reinterpret_cast<PFN_vkCreateDebugUtilsMessengerEXT>(load("vkCreateDebugUtilsMessengerEXT"));
    destroy_messenger_ = reinterpret_cast<PFN_vkDestroyDebugUtilsMessengerEXT>(load("vkDestroyDebugUtilsMessengerEXT"));
    cmd_begin_label_ = reinterpret_cast<PFN_vkCmdBeginDebugUtilsLabelEXT>(load("vkCmdBeginDebugUtilsLabelEXT"));
    cmd_end_label_ = reinterpret_cast<PFN_vkCmdEndDebugUtilsLabelEXT>(load("vkCmdEndDebugUtilsLabelEXT"));
    set_object_name_ = reinterpret_cast<PFN_vkSetDebugUtilsObjectNameEXT>(load("vkSetDebugUtilsObjectNameEXT"));
  }
  if (validation_enabled_) {
    messenger_info.pNext = nullptr;
    SGB_VK_CHECK(create_messenger_(instance_, &messenger_info, nullptr, &messenger_));
  }
}

std::vector<DeviceInfo> Context::enumerate_devices() {
  VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
  app.apiVersion = VK_API_VERSION_1_3;
  VkInstanceCreateInfo info{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
  info.pApplicationInfo = &app;
  VkInstance instance = VK_NULL_HANDLE;
  SGB_VK_CHECK(vkCreateInstance(&info, nullptr, &instance));
  uint32_t count = 0;
  std::vector<VkPhysicalDevice> pds;
  VkResult r = vkEnumeratePhysicalDevices(instance, &count, nullptr);
  if (r == VK_SUCCESS) {
    pds.resize(count);
    r = vkEnumeratePhysicalDevices(instance, &count, pds.data());
  }
  if (r != VK_SUCCESS && r != VK_INCOMPLETE) {
    vkDestroyInstance(instance, nullptr);
    throw_vk_error(r, "vkEnumeratePhysicalDevices(instance, &count, ...)", __FILE__, __LINE__);
  }
  pds.resize(count);
  std::vector<DeviceInfo> out;
  for (VkPhysicalDevice pd : pds) out.push_back(describe(pd));
  vkDestroyInstance(instance, nullptr);
  return out;
}

void Context::select_device(const ContextOptions& options) {
  DevicePreference preference = options.device;
  std::string name_filter = options.device_name;
  if (options.allow_environment_override) {
    if (const char* env = std::getenv("SGB_DEVICE"); env && *env) {
      std::string v = lower(env);
      if (v == "gpu") {
        preference = DevicePreference::Gpu;
        name_filter.clear();
      } else if (v == "cpu") {
        preference = DevicePreference::Cpu;
        name_filter.clear();
      } else if (v == "auto") {
        preference = DevicePreference::Auto;
        name_filter.clear();
      } else {
        name_filter = env;
      }
    }
  }

  uint32_t count = 0;
  SGB_VK_CHECK(vkEnumeratePhysicalDevices(instance_, &count, nullptr));
  std::vector<VkPhysicalDevice> pds(count);
  SGB_VK_CHECK(vkEnumeratePhysicalDevices(instance_, &count, pds.data()));

  struct Candidate {
    VkPhysicalDevice pd;
    DeviceInfo info;
    uint32_t family;
    std::string rejected;  // why it does not fit, empty if it does
  };
  std::vector<Candidate> candidates;
  std::vector<DeviceInfo> all;
  for (VkPhysicalDevice pd : pds) {
    Candidate c{pd, describe(pd), UINT32_MAX, {}};
    all.push_back(c.info);
    uint32_t nf = 0;
    vkGetPhysicalDeviceQueueFamilyProperties(pd, &nf, nullptr);
    std::vector<VkQueueFamilyProperties> families(nf);
    vkGetPhysicalDeviceQueueFamilyProperties(pd, &nf, families.data());
    // Prefer a family with compute and timestamps; graphics|compute is fine (lavapipe has one).
    for (uint32_t f = 0; f < nf; ++f) {
      if (!(families[f].queueFlags & VK_QUEUE_COMPUTE_BIT)) continue;
      if (c.family == UINT32_MAX || (families[f].timestampValidBits > 0 && families[c.family].timestampValidBits == 0))
        c.family = f;
    }
    if (c.info.api_version < VK_API_VERSION_1_3) c.rejected = "Vulkan 1.3 not supported";
    else if (c.family == UINT32_MAX) c.rejected = "no compute queue";
    else if (!name_filter.empty() && lower(c.info.name).find(lower(name_filter)) == std::string::npos)
      c.rejected = "name does not contain '" + name_filter + "'";
    else if (preference == DevicePreference::Gpu && !is_gpu(c.info.type)) c.rejected = "not a GPU (GPU requested)";
    else if (preference == DevicePreference::Cpu && c.info.type != VK_PHYSICAL_DEVICE_TYPE_CPU)
      c.rejected = "not a CPU device (CPU requested)";
    candidates.push_back(std::move(c));
  }

  const Candidate* best = nullptr;
  for (const Candidate& c : candidates) {
    if (!c.rejected.empty()) continue;
    if (!best || gpu_rank(c.info.type) < gpu_rank(best->info.type)) best = &c;
  }
  if (!best) {
    std::string why;
    for (const Candidate& c : candidates) why += fmt::format("  {}: {}\n", c.info.name, c.rejected);
    const char* wanted = preference == DevicePreference::Gpu ? "a GPU" : preference == DevicePreference::Cpu ? "a CPU device (lavapipe)" : "any device";
    throw Error(fmt::format(
        "no Vulkan device fits: wanted {}{} with Vulkan 1.3 and a compute queue.\nDevices found:\n{}{}"
        "Use --device auto|gpu|cpu or SGB_DEVICE=auto|gpu|cpu|<name>; tools/scripts/setup.sh installs lavapipe.",
        wanted, name_filter.empty() ? "" : " named like '" + name_filter + "'", describe_list(all), why));
  }
  physical_device_ = best->pd;
  queue_family_ = best->family;
  device_info_ = best->info;
  vkGetPhysicalDeviceProperties(physical_device_, &properties_);
  vkGetPhysicalDeviceMemoryProperties(physical_device_, &memory_properties_);
  uint32_t nf = 0;
  vkGetPhysicalDeviceQueueFamilyProperties(physical_device_, &nf, nullptr);
  std::vector<VkQueueFamilyProperties> families(nf);
  vkGetPhysicalDeviceQueueFamilyProperties(physical_device_, &nf, families.data());
  timestamp_valid_bits_ = families[queue_family_].timestampValidBits;
}

void Context::create_device() {
  VkPhysicalDeviceVulkan13Features supported13{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_3_FEATURES};
  VkPhysicalDeviceFeatures2 supported{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2, &supported13};
  vkGetPhysicalDeviceFeatures2(physical_device_, &supported);
  // maintenance4: glslang's SPIR-V 1.6 output declares work-group sizes with LocalSizeId.
  if (!supported13.synchronization2 || !supported13.maintenance4)
    throw Error(fmt::format("device {} lacks synchronization2 or maintenance4 (Vulkan 1.3 core features); pick another with "
                            "--device",
                            device_info_.name));

  VkPhysicalDeviceVulkan13Features enable13{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_3_FEATURES};
  enable13.synchronization2 = VK_TRUE;
  enable13.maintenance4 = VK_TRUE;
  VkPhysicalDeviceFeatures2 enable{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2, &enable13};
  // float64 in shaders where the device has it: the device PCA's sums and small steps (bake/device_pca.h),
  // which checks for it.
  enable.features.shaderFloat64 = supported.features.shaderFloat64;

  float priority = 1.0f;
  VkDeviceQueueCreateInfo queue_info{VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO};
  queue_info.queueFamilyIndex = queue_family_;
  queue_info.queueCount = 1;
  queue_info.pQueuePriorities = &priority;

  VkDeviceCreateInfo info{VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO, &enable};
  info.queueCreateInfoCount = 1;
  info.pQueueCreateInfos = &queue_info;
  SGB_VK_CHECK(vkCreateDevice(physical_device_, &info, nullptr, &device_));
  vkGetDeviceQueue(device_, queue_family_, 0, &queue_);
}

uint64_t Context::timestamp_mask() const {
  return timestamp_valid_bits_ >= 64 ? ~uint64_t(0) : ((uint64_t(1) << timestamp_valid_bits_) - 1);
}

size_t Context::validation_message_count() const {
  std::lock_guard lock(messages_mutex_);
  return messages_.size();
}

std::vector<ValidationMessage> Context::validation_messages() const {
  std::lock_guard lock(messages_mutex_);
  return messages_;
}

void Context::clear_validation_messages() {
  std::lock_guard lock(messages_mutex_);
  messages_.clear();
}

void Context::begin_label(VkCommandBuffer cmd, const char* name) const {
  if (!cmd_begin_label_) return;
  VkDebugUtilsLabelEXT label{VK_STRUCTURE_TYPE_DEBUG_UTILS_LABEL_EXT};
  label.pLabelName = name;
  cmd_begin_label_(cmd, &label);
}

void Context::end_label(VkCommandBuffer cmd) const {
  if (cmd_end_label_) cmd_end_label_(cmd);
}

void Context::set_object_name(VkObjectType type, uint64_t handle, const char* name) const {
  if (!set_object_name_ || !device_) return;
  VkDebugUtilsObjectNameInfoEXT info{VK_STRUCTURE_TYPE_DEBUG_UTILS_OBJECT_NAME_INFO_EXT};
  info.objectType = type;
  info.objectHandle = handle;
  info.pObjectName = name;
  set_object_name_(device_, &info);
}

}  // namespace sgb::vk
