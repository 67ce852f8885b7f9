#pragma once
// A device-local buffer that outlives frames (scene geometry, the BVH, the environment map):
// uploaded once through a graph (host staging -> device copy), then imported into every frame's
// graph, which tracks its last access across executions.
#include <cstdint>
#include <memory>
#include <string>

#include "graph/graph_executor.h"

namespace sgb::passes {

class PersistentBuffer {
 public:
  // Uploads `bytes` bytes (at least 4: Vulkan has no empty buffers; zero bytes makes a 16-byte
  // zeroed buffer). Throws sgb::InputError naming `name` when the data exceeds one storage
  // binding's range on this device (maxStorageBufferRange).
  // With `texel_format` other than VK_FORMAT_UNDEFINED the buffer also gets a uniform texel
  // buffer view of that format (texel_view()).
  static std::unique_ptr<PersistentBuffer> upload(graph::GraphExecutor& executor, const std::string& name, const void* data,
                                                  uint64_t bytes, VkFormat texel_format = VK_FORMAT_UNDEFINED);
  ~PersistentBuffer();

  graph::BufferHandle import(graph::Graph& graph) {
    return graph.import(name_, graph::BufferDesc{buffer_.size_bytes(), false}, &physical_, physical_.last_access);
  }
  uint64_t size_bytes() const { return buffer_.size_bytes(); }
  const std::string& name() const { return name_; }
  VkBufferView texel_view() const { return view_; }

 private:
  PersistentBuffer() = default;
  std::string name_;
  vk::Buffer buffer_;
  graph::ImportedPhysical physical_;
  VkBufferView view_ = VK_NULL_HANDLE;
  VkDevice device_ = VK_NULL_HANDLE;
};

}  // namespace sgb::passes
