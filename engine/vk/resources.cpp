#include "vk/resources.h"

#include <fmt/format.h>

#include <utility>

#include "vk/check.h"
#include "vk/context.h"

namespace sgb::vk {

Buffer::Buffer(Context& context, Allocator& allocator, VkDeviceSize size, VkBufferUsageFlags usage, MemoryUsage memory,
               const std::string& name)
    : context_(&context), allocator_(&allocator), size_(size) {
  if (size == 0) throw Error(fmt::format("buffer '{}': size 0 is not allowed", name));
  VkBufferCreateInfo info{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
  info.size = size;
  info.usage = usage;
  info.sharingMode = VK_SHARING_MODE_EXCLUSIVE;
  SGB_VK_CHECK(vkCreateBuffer(context.device(), &info, nullptr, &buffer_));
  try {
    VkMemoryRequirements req;
    vkGetBufferMemoryRequirements(context.device(), buffer_, &req);
    allocation_ = allocator.allocate(req, memory, true, name.c_str());
    SGB_VK_CHECK(vkBindBufferMemory(context.device(), buffer_, allocation_.memory, allocation_.offset));
  } catch (...) {
    release();
    throw;
  }
  context.set_object_name(VK_OBJECT_TYPE_BUFFER, uint64_t(buffer_), name.c_str());
}

Buffer::~Buffer() { release(); }

void Buffer::release() {
  if (buffer_) vkDestroyBuffer(context_->device(), buffer_, nullptr);
  if (allocation_.valid()) allocator_->free(allocation_);
  buffer_ = VK_NULL_HANDLE;
}

Buffer::Buffer(Buffer&& o) noexcept { *this = std::move(o); }

Buffer& Buffer::operator=(Buffer&& o) noexcept {
  if (this != &o) {
    release();
    context_ = o.context_;
    allocator_ = o.allocator_;
    buffer_ = std::exchange(o.buffer_, VK_NULL_HANDLE);
    size_ = o.size_;
    allocation_ = std::exchange(o.allocation_, Allocation{});
  }
  return *this;
}

Image::Image(Context& context, Allocator& allocator, uint32_t width, uint32_t height, VkFormat format,
             VkImageUsageFlags usage, const std::string& name)
    : context_(&context), allocator_(&allocator), format_(format), width_(width), height_(height) {
  const uint32_t max_dim = context.properties().limits.maxImageDimension2D;
  if (width == 0 || height == 0 || width > max_dim || height > max_dim)
    throw Error(fmt::format("image '{}': size {}x{} is outside 1..{} on {}", name, width, height, max_dim,
                            context.device_info().name));
  VkFormatProperties fp;
  vkGetPhysicalDeviceFormatProperties(context.physical_device(), format, &fp);
  if ((usage & VK_IMAGE_USAGE_STORAGE_BIT) && !(fp.optimalTilingFeatures & VK_FORMAT_FEATURE_STORAGE_IMAGE_BIT))
    throw Error(fmt::format("image '{}': format {} cannot be a storage image on {}", name, int(format), context.device_info().name));

  VkImageCreateInfo info{VK_STRUCTURE_TYPE_IMAGE_CREATE_INFO};
  info.imageType = VK_IMAGE_TYPE_2D;
  info.format = format;
  info.extent = {width, height, 1};
  info.mipLevels = 1;
  info.arrayLayers = 1;
  info.samples = VK_SAMPLE_COUNT_1_BIT;
  info.tiling = VK_IMAGE_TILING_OPTIMAL;
  info.usage = usage;
  info.sharingMode = VK_SHARING_MODE_EXCLUSIVE;
  info.initialLayout = VK_IMAGE_LAYOUT_UNDEFINED;
  SGB_VK_CHECK(vkCreateImage(context.device(), &info, nullptr, &image_));
  try {
    VkMemoryRequirements req;
    vkGetImageMemoryRequirements(context.device(), image_, &req);
    allocation_ = allocator.allocate(req, MemoryUsage::DeviceLocal, false, name.c_str());
    SGB_VK_CHECK(vkBindImageMemory(context.device(), image_, allocation_.memory, allocation_.offset));
    VkImageViewCreateInfo view{VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO};
    view.image = image_;
    view.viewType = VK_IMAGE_VIEW_TYPE_2D;
    view.format = format;
    view.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
    SGB_VK_CHECK(vkCreateImageView(context.device(), &view, nullptr, &view_));
  } catch (...) {
    release();
    throw;
  }
  context.set_object_name(VK_OBJECT_TYPE_IMAGE, uint64_t(image_), name.c_str());
}

Image::~Image() { release(); }

void Image::release() {
  if (view_) vkDestroyImageView(context_->device(), view_, nullptr);
  if (image_) vkDestroyImage(context_->device(), image_, nullptr);
  if (allocation_.valid()) allocator_->free(allocation_);
  view_ = VK_NULL_HANDLE;
  image_ = VK_NULL_HANDLE;
}

Image::Image(Image&& o) noexcept { *this = std::move(o); }

Image& Image::operator=(Image&& o) noexcept {
  if (this != &o) {
    release();
    context_ = o.context_;
    allocator_ = o.allocator_;
    image_ = std::exchange(o.image_, VK_NULL_HANDLE);
    view_ = std::exchange(o.view_, VK_NULL_HANDLE);
    format_ = o.format_;
    width_ = o.width_;
    height_ = o.height_;
    allocation_ = std::exchange(o.allocation_, Allocation{});
  }
  return *this;
}

}  // namespace sgb::vk
