#pragma once
// A small device-memory allocator (VMA is not packaged in Debian 12). Memory is reserved in
// blocks of 64 MiB per (memory type, linear or optimal) pair and sub-allocated first-fit with
// coalescing on free; larger requests get a block of their own. Buffers and optimal-tiling
// images never share a block, so bufferImageGranularity never matters. Host-visible blocks stay
// mapped for their whole life.
#include <vulkan/vulkan.h>

#include <cstdint>
#include <map>
#include <memory>
#include <vector>

namespace sgb::vk {

class Context;

enum class MemoryUsage {
  DeviceLocal,  // the GPU's own memory (on lavapipe it is host-visible too)
  Upload,       // host writes, device reads: host-visible, coherent
  Readback,     // device writes, host reads: host-visible, coherent, cached if possible
};

struct Allocation {
  VkDeviceMemory memory = VK_NULL_HANDLE;
  VkDeviceSize offset = 0;
  VkDeviceSize size = 0;
  void* mapped = nullptr;  // host pointer to offset, or nullptr
  uint32_t block = UINT32_MAX;
  bool valid() const { return memory != VK_NULL_HANDLE; }
};

struct MemoryStats {
  uint64_t reserved_bytes = 0;       // device memory held in blocks now
  uint64_t used_bytes = 0;           // sub-allocated now
  uint64_t peak_used_bytes = 0;
  uint64_t peak_reserved_bytes = 0;
  uint32_t blocks = 0;
};

class Allocator {
 public:
  static constexpr VkDeviceSize kBlockSize = VkDeviceSize(64) << 20;

  explicit Allocator(Context& context);
  ~Allocator();
  Allocator(const Allocator&) = delete;
  Allocator& operator=(const Allocator&) = delete;

  // `linear`: true for buffers (and linear images), false for optimal-tiling images.
  Allocation allocate(const VkMemoryRequirements& requirements, MemoryUsage usage, bool linear, const char* what);
  void free(Allocation& allocation);
  MemoryStats stats() const { return stats_; }
  // Returns empty blocks to the driver.
  void trim();

 private:
  struct Block {
    VkDeviceMemory memory = VK_NULL_HANDLE;
    VkDeviceSize size = 0;
    uint32_t type = 0;
    bool linear = true;
    bool dedicated = false;
    void* mapped = nullptr;
    std::map<VkDeviceSize, VkDeviceSize> free_ranges;  // offset -> size
    VkDeviceSize used = 0;
  };
  uint32_t choose_type(uint32_t allowed_types, MemoryUsage usage, const char* what) const;
  uint32_t new_block(uint32_t type, VkDeviceSize size, bool linear, bool dedicated, const char* what);
  bool try_place(Block& block, VkDeviceSize size, VkDeviceSize alignment, VkDeviceSize& offset);

  Context& context_;
  std::vector<Block> blocks_;
  MemoryStats stats_;
};

}  // namespace sgb::vk
