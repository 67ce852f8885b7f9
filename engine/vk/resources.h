#pragma once
// Buffers and storage images with memory from the Allocator. Move-only; destroyed in the
// destructor (the Context and Allocator must outlive them).
#include <vulkan/vulkan.h>

#include <cstdint>
#include <string>

#include "vk/memory.h"

namespace sgb::vk {

class Context;

class Buffer {
 public:
  Buffer() = default;
  Buffer(Context& context, Allocator& allocator, VkDeviceSize size_bytes, VkBufferUsageFlags usage, MemoryUsage memory,
         const std::string& name);
  ~Buffer();
  Buffer(Buffer&& other) noexcept;
  Buffer& operator=(Buffer&& other) noexcept;
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;

  VkBuffer handle() const { return buffer_; }
  VkDeviceSize size_bytes() const { return size_; }
  // Host pointer for host-visible memory, nullptr otherwise.
  void* mapped() const { return allocation_.mapped; }
  bool valid() const { return buffer_ != VK_NULL_HANDLE; }

 private:
  void release();
  Context* context_ = nullptr;
  Allocator* allocator_ = nullptr;
  VkBuffer buffer_ = VK_NULL_HANDLE;
  VkDeviceSize size_ = 0;
  Allocation allocation_;
};

class Image {
 public:
  Image() = default;
  // A 2D, single-mip, optimal-tiling image with a view of the whole image.
  Image(Context& context, Allocator& allocator, uint32_t width, uint32_t height, VkFormat format, VkImageUsageFlags usage,
        const std::string& name);
  ~Image();
  Image(Image&& other) noexcept;
  Image& operator=(Image&& other) noexcept;
  Image(const Image&) = delete;
  Image& operator=(const Image&) = delete;

  VkImage handle() const { return image_; }
  VkImageView view() const { return view_; }
  VkFormat format() const { return format_; }
  uint32_t width() const { return width_; }
  uint32_t height() const { return height_; }
  bool valid() const { return image_ != VK_NULL_HANDLE; }

 private:
  void release();
  Context* context_ = nullptr;
  Allocator* allocator_ = nullptr;
  VkImage image_ = VK_NULL_HANDLE;
  VkImageView view_ = VK_NULL_HANDLE;
  VkFormat format_ = VK_FORMAT_UNDEFINED;
  uint32_t width_ = 0, height_ = 0;
  Allocation allocation_;
};

}  // namespace sgb::vk
