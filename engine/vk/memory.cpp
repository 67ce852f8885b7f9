#include "vk/memory.h"

#include <fmt/format.h>

#include "vk/check.h"
#include "vk/context.h"

namespace sgb::vk {

Allocator::Allocator(Context& context) : context_(context) {}

Allocator::~Allocator() {
  for (Block& b : blocks_) {
    if (b.memory) vkFreeMemory(context_.device(), b.memory, nullptr);
  }
}

uint32_t Allocator::choose_type(uint32_t allowed, MemoryUsage usage, const char* what) const {
  const VkPhysicalDeviceMemoryProperties& mp = context_.memory_properties();
  VkMemoryPropertyFlags required = 0, preferred = 0;
  switch (usage) {
    case MemoryUsage::DeviceLocal:
      preferred = VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT;
      break;
    case MemoryUsage::Upload:
      required = VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
      break;
    case MemoryUsage::Readback:
      required = VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
      preferred = VK_MEMORY_PROPERTY_HOST_CACHED_BIT;
      break;
  }
  int best = -1;
  for (uint32_t i = 0; i < mp.memoryTypeCount; ++i) {
    if (!(allowed & (1u << i))) continue;
    VkMemoryPropertyFlags f = mp.memoryTypes[i].propertyFlags;
    if ((f & required) != required) continue;
    if (best < 0) best = int(i);
    if ((f & preferred) == preferred && (mp.memoryTypes[best].propertyFlags & preferred) != preferred) best = int(i);
  }
  if (best < 0)
    throw Error(fmt::format("no memory type for {}: allowed type bits 0x{:x}, required property flags 0x{:x} on {}", what,
                            allowed, required, context_.device_info().name));
  return uint32_t(best);
}

uint32_t Allocator::new_block(uint32_t type, VkDeviceSize size, bool linear, bool dedicated, const char* what) {
  VkMemoryAllocateInfo info{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
  info.allocationSize = size;
  info.memoryTypeIndex = type;
  Block b;
  VkResult r = vkAllocateMemory(context_.device(), &info, nullptr, &b.memory);
  if (r != VK_SUCCESS)
    throw Error(fmt::format("vkAllocateMemory of {:.1f} MiB for {} returned {} (device memory reserved now: {:.1f} MiB); "
                            "reduce the image size or the batch size",
                            double(size) / (1 << 20), what, to_string(r), double(stats_.reserved_bytes) / (1 << 20)));
  b.size = size;
  b.type = type;
  b.linear = linear;
  b.dedicated = dedicated;
  b.free_ranges[0] = size;
  if (context_.memory_properties().memoryTypes[type].propertyFlags & VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT)
    SGB_VK_CHECK(vkMapMemory(context_.device(), b.memory, 0, VK_WHOLE_SIZE, 0, &b.mapped));
  stats_.reserved_bytes += size;
  stats_.peak_reserved_bytes = std::max(stats_.peak_reserved_bytes, stats_.reserved_bytes);
  stats_.blocks++;
  // Reuse a slot left by trim() so that block indices held by live allocations stay valid.
  for (uint32_t i = 0; i < blocks_.size(); ++i) {
    if (!blocks_[i].memory) {
      blocks_[i] = std::move(b);
      return i;
    }
  }
  blocks_.push_back(std::move(b));
  return uint32_t(blocks_.size() - 1);
}

bool Allocator::try_place(Block& block, VkDeviceSize size, VkDeviceSize alignment, VkDeviceSize& offset) {
  for (auto it = block.free_ranges.begin(); it != block.free_ranges.end(); ++it) {
    VkDeviceSize start = (it->first + alignment - 1) / alignment * alignment;
    VkDeviceSize end = it->first + it->second;
    if (start + size > end) continue;
    VkDeviceSize range_start = it->first;
    block.free_ranges.erase(it);
    if (start > range_start) block.free_ranges[range_start] = start - range_start;
    if (start + size < end) block.free_ranges[start + size] = end - (start + size);
    offset = start;
    return true;
  }
  return false;
}

Allocation Allocator::allocate(const VkMemoryRequirements& req, MemoryUsage usage, bool linear, const char* what) {
  uint32_t type = choose_type(req.memoryTypeBits, usage, what);
  VkDeviceSize alignment = std::max<VkDeviceSize>(req.alignment, 16);
  uint32_t block_index = UINT32_MAX;
  VkDeviceSize offset = 0;
  if (req.size > kBlockSize / 2) {
    block_index = new_block(type, req.size, linear, true, what);
    try_place(blocks_[block_index], req.size, 1, offset);
  } else {
    for (uint32_t i = 0; i < blocks_.size() && block_index == UINT32_MAX; ++i) {
      Block& b = blocks_[i];
      if (b.memory && !b.dedicated && b.type == type && b.linear == linear && try_place(b, req.size, alignment, offset))
        block_index = i;
    }
    if (block_index == UINT32_MAX) {
      block_index = new_block(type, kBlockSize, linear, false, what);
      try_place(blocks_[block_index], req.size, alignment, offset);
    }
  }
  Block& b = blocks_[block_index];
  b.used += req.size;
  stats_.used_bytes += req.size;
  stats_.peak_used_bytes = std::max(stats_.peak_used_bytes, stats_.used_bytes);
  Allocation a;
  a.memory = b.memory;
  a.offset = offset;
  a.size = req.size;
  a.mapped = b.mapped ? static_cast<char*>(b.mapped) + offset : nullptr;
  a.block = block_index;
  return a;
}

void Allocator::free(Allocation& a) {
  if (!a.valid()) return;
  Block& b = blocks_.at(a.block);
  // Insert the range and merge with its neighbours.
  auto [it, inserted] = b.free_ranges.emplace(a.offset, a.size);
  if (!inserted) throw Error(fmt::format("allocator: double free at offset {} in block {}", a.offset, a.block));
  if (auto next = std::next(it); next != b.free_ranges.end() && it->first + it->second == next->first) {
    it->second += next->second;
    b.free_ranges.erase(next);
  }
  if (it != b.free_ranges.begin()) {
    auto prev = std::prev(it);
    if (prev->first + prev->second == it->first) {
      prev->second += it->second;
      b.free_ranges.erase(it);
    }
  }
  b.used -= a.size;
  stats_.used_bytes -= a.size;
  if (b.dedicated) {
    vkFreeMemory(context_.device(), b.memory, nullptr);
    stats_.reserved_bytes -= b.size;
    stats_.blocks--;
    b = Block{};
  }
  a = Allocation{};
}

void Allocator::trim() {
  for (Block& b : blocks_) {
    if (b.memory && b.used == 0) {
      vkFreeMemory(context_.device(), b.memory, nullptr);
      stats_.reserved_bytes -= b.size;
      stats_.blocks--;
      b = Block{};
    }
  }
}

}  // namespace sgb::vk
