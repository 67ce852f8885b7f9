#include "passes/persistent_buffer.h"

#include <fmt/format.h>

#include <cstring>

#include "core/error.h"
#include "vk/check.h"
#include "passes/copy_passes.h"

namespace sgb::passes {

using namespace graph;

std::unique_ptr<PersistentBuffer> PersistentBuffer::upload(GraphExecutor& executor, const std::string& name, const void* data,
                                                           uint64_t bytes, VkFormat texel_format) {
  vk::Context& context = executor.context();
  const uint64_t size = bytes < 16 ? 16 : (bytes + 3) / 4 * 4;
  const uint64_t max_range = context.properties().limits.maxStorageBufferRange;
  if (size > max_range)
    throw InputError(fmt::format("'{}' needs {:.1f} MiB, more than one storage buffer binding allows on {} ({:.1f} MiB); "
                                 "use a smaller scene or map",
                                 name, double(size) / (1 << 20), context.device_info().name, double(max_range) / (1 << 20)));
  std::unique_ptr<PersistentBuffer> result(new PersistentBuffer());
  result->name_ = name;
  vk::Buffer staging(context, executor.allocator(), size, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, vk::MemoryUsage::Upload,
                     name + "-staging");
  std::memset(staging.mapped(), 0, size);
  if (bytes > 0) std::memcpy(staging.mapped(), data, bytes);
  VkBufferUsageFlags usage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT |
                             VK_BUFFER_USAGE_TRANSFER_SRC_BIT | VK_BUFFER_USAGE_UNIFORM_TEXEL_BUFFER_BIT |
                             VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT;
  if (texel_format != VK_FORMAT_UNDEFINED) {
    // The view may also serve as a storage texel buffer (read as an image: bake-maps) where the
    // format allows it; a buffer with that usage may only have views of such formats.
    VkFormatProperties props;
    vkGetPhysicalDeviceFormatProperties(context.physical_device(), texel_format, &props);
    if (props.bufferFeatures & VK_FORMAT_FEATURE_STORAGE_TEXEL_BUFFER_BIT) usage |= VK_BUFFER_USAGE_STORAGE_TEXEL_BUFFER_BIT;
  }
  result->buffer_ = vk::Buffer(context, executor.allocator(), size, usage, vk::MemoryUsage::DeviceLocal, name);
  result->physical_ = ImportedPhysical{&result->buffer_, nullptr, Access::None};
  if (texel_format != VK_FORMAT_UNDEFINED) {
    VkBufferViewCreateInfo info{VK_STRUCTURE_TYPE_BUFFER_VIEW_CREATE_INFO};
    info.buffer = result->buffer_.handle();
    info.format = texel_format;
    info.offset = 0;
    info.range = VK_WHOLE_SIZE;
    SGB_VK_CHECK(vkCreateBufferView(context.device(), &info, nullptr, &result->view_));
    result->device_ = context.device();
  }

  ImportedPhysical staging_physical{&staging, nullptr, Access::HostWrite};
  Graph g;
  BufferHandle src = g.import(name + "-staging", BufferDesc{size, true}, &staging_physical, Access::HostWrite);
  BufferHandle dst = g.import(name, BufferDesc{size, false}, &result->physical_, Access::None);
  dst = add_upload_pass(g, "upload-" + name, src, dst);
  g.export_resource(dst, Access::StorageRead);
  executor.execute(g);
  return result;
}

PersistentBuffer::~PersistentBuffer() {
  if (view_ != VK_NULL_HANDLE) vkDestroyBufferView(device_, view_, nullptr);
}

}  // namespace sgb::passes
