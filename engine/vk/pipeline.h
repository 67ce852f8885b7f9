#pragma once
// Compute pipelines from the embedded SPIR-V, their descriptor set layouts, and per-frame
// descriptor sets. One descriptor set (set 0) per pipeline plus push constants: the shaders'
// binding numbers come from shaders/shared/*.h.
#include <vulkan/vulkan.h>

#include <cstdint>
#include <map>
#include <memory>
#include <span>
#include <utility>
#include <string>
#include <vector>

namespace sgb::vk {

class Context;

struct BindingDecl {
  uint32_t binding = 0;
  VkDescriptorType type = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
};

// A pipeline's specialization: value i is the shader's `layout(constant_id = i)` uint (or bool:
// 0 or 1). Shaders fold their variant switches into these, so that code a variant does not run is
// compiled out: lavapipe executes both sides of every branch the 8 lanes do not agree on.
using Specialization = std::vector<uint32_t>;

class ComputePipeline {
 public:
  ComputePipeline(Context& context, const std::string& shader_name, std::span<const BindingDecl> bindings,
                  uint32_t push_constant_bytes, std::span<const uint32_t> specialization = {});
  ~ComputePipeline();
  ComputePipeline(const ComputePipeline&) = delete;
  ComputePipeline& operator=(const ComputePipeline&) = delete;

  VkPipeline pipeline() const { return pipeline_; }
  VkPipelineLayout layout() const { return layout_; }
  VkDescriptorSetLayout set_layout() const { return set_layout_; }
  const std::string& name() const { return name_; }
  const std::vector<BindingDecl>& bindings() const { return bindings_; }
  uint32_t push_constant_bytes() const { return push_bytes_; }

 private:
  void destroy();
  Context& context_;
  std::string name_;
  std::vector<BindingDecl> bindings_;
  uint32_t push_bytes_ = 0;
  VkShaderModule module_ = VK_NULL_HANDLE;
  VkDescriptorSetLayout set_layout_ = VK_NULL_HANDLE;
  VkPipelineLayout layout_ = VK_NULL_HANDLE;
  VkPipeline pipeline_ = VK_NULL_HANDLE;
};

// Pipelines by shader name, created on first use and kept for the context's life.
class PipelineCache {
 public:
  explicit PipelineCache(Context& context) : context_(context) {}
  // One pipeline per shader name and specialization.
  ComputePipeline& get(const std::string& shader_name, std::span<const BindingDecl> bindings, uint32_t push_constant_bytes,
                       std::span<const uint32_t> specialization = {});
  size_t size() const { return pipelines_.size(); }

 private:
  Context& context_;
  std::map<std::pair<std::string, Specialization>, std::unique_ptr<ComputePipeline>> pipelines_;
};

// Descriptor sets that live for one graph execution: pools grow on demand and are reset at the
// start of the next execution (after the previous one's fence was waited on).
class DescriptorAllocator {
 public:
  explicit DescriptorAllocator(Context& context) : context_(context) {}
  ~DescriptorAllocator();
  DescriptorAllocator(const DescriptorAllocator&) = delete;
  DescriptorAllocator& operator=(const DescriptorAllocator&) = delete;

  VkDescriptorSet allocate(VkDescriptorSetLayout layout);
  void reset();

 private:
  VkDescriptorPool new_pool();
  Context& context_;
  std::vector<VkDescriptorPool> pools_;
  size_t current_ = 0;
};

// Collects descriptor writes for one set, then applies them, checking them against the
// pipeline's declared bindings (a missing or mistyped binding is an error naming the pipeline).
class DescriptorWriter {
 public:
  DescriptorWriter& storage_buffer(uint32_t binding, VkBuffer buffer, VkDeviceSize offset = 0, VkDeviceSize range = VK_WHOLE_SIZE);
  DescriptorWriter& uniform_buffer(uint32_t binding, VkBuffer buffer, VkDeviceSize offset = 0, VkDeviceSize range = VK_WHOLE_SIZE);
  DescriptorWriter& storage_image(uint32_t binding, VkImageView view);
  DescriptorWriter& uniform_texel_buffer(uint32_t binding, VkBufferView view);
  DescriptorWriter& storage_texel_buffer(uint32_t binding, VkBufferView view);
  void write(Context& context, const ComputePipeline& pipeline, VkDescriptorSet set) const;

 private:
  struct Entry {
    uint32_t binding;
    VkDescriptorType type;
    VkDescriptorBufferInfo buffer;
    VkDescriptorImageInfo image;
    VkBufferView texel_view = VK_NULL_HANDLE;
  };
  std::vector<Entry> entries_;
};

}  // namespace sgb::vk
