#include "vk/pipeline.h"

#include <fmt/format.h>

#include <algorithm>

#include "embedded.h"
#include "vk/check.h"
#include "vk/context.h"

namespace sgb::vk {

ComputePipeline::ComputePipeline(Context& context, const std::string& shader_name, std::span<const BindingDecl> bindings,
                                 uint32_t push_constant_bytes, std::span<const uint32_t> specialization)
    : context_(context), name_(shader_name), bindings_(bindings.begin(), bindings.end()), push_bytes_(push_constant_bytes) {
  const shaders::Spirv* spirv = nullptr;
  try {
    spirv = &shaders::find(shader_name);
  } catch (const std::exception& e) {
    throw Error(e.what());
  }
  if (push_constant_bytes > context.properties().limits.maxPushConstantsSize)
    throw Error(fmt::format("pipeline '{}': {} bytes of push constants exceed the device's {}", shader_name,
                            push_constant_bytes, context.properties().limits.maxPushConstantsSize));
  VkDevice device = context.device();
  try {
    VkShaderModuleCreateInfo module_info{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
    module_info.codeSize = spirv->word_count * sizeof(uint32_t);
    module_info.pCode = spirv->words;
    SGB_VK_CHECK(vkCreateShaderModule(device, &module_info, nullptr, &module_));

    std::vector<VkDescriptorSetLayoutBinding> layout_bindings;
    for (const BindingDecl& b : bindings_) {
      VkDescriptorSetLayoutBinding lb{};
      lb.binding = b.binding;
      lb.descriptorType = b.type;
      lb.descriptorCount = 1;
      lb.stageFlags = VK_SHADER_STAGE_COMPUTE_BIT;
      layout_bindings.push_back(lb);
    }
    VkDescriptorSetLayoutCreateInfo set_info{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
    set_info.bindingCount = uint32_t(layout_bindings.size());
    set_info.pBindings = layout_bindings.data();
    SGB_VK_CHECK(vkCreateDescriptorSetLayout(device, &set_info, nullptr, &set_layout_));

    VkPushConstantRange range{VK_SHADER_STAGE_COMPUTE_BIT, 0, push_constant_bytes};
    VkPipelineLayoutCreateInfo layout_info{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
    layout_info.setLayoutCount = 1;
    layout_info.pSetLayouts = &set_layout_;
    layout_info.pushConstantRangeCount = push_constant_bytes ? 1 : 0;
    layout_info.pPushConstantRanges = &range;
    SGB_VK_CHECK(vkCreatePipelineLayout(device, &layout_info, nullptr, &layout_));

    VkComputePipelineCreateInfo info{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
    info.stage = {VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO};
    info.stage.stage = VK_SHADER_STAGE_COMPUTE_BIT;
    info.stage.module = module_;
    info.stage.pName = "main";
    std::vector<VkSpecializationMapEntry> entries(specialization.size());
    for (uint32_t i = 0; i < entries.size(); ++i) entries[i] = {i, uint32_t(i * sizeof(uint32_t)), sizeof(uint32_t)};
    VkSpecializationInfo spec{uint32_t(entries.size()), entries.data(), specialization.size_bytes(), specialization.data()};
    if (!specialization.empty()) info.stage.pSpecializationInfo = &spec;
    info.layout = layout_;
    SGB_VK_CHECK(vkCreateComputePipelines(device, VK_NULL_HANDLE, 1, &info, nullptr, &pipeline_));
  } catch (...) {
    destroy();
    throw;
  }
  context.set_object_name(VK_OBJECT_TYPE_PIPELINE, uint64_t(pipeline_), shader_name.c_str());
}

ComputePipeline::~ComputePipeline() { destroy(); }

void ComputePipeline::destroy() {
  VkDevice device = context_.device();
  if (pipeline_) vkDestroyPipeline(device, pipeline_, nullptr);
  if (layout_) vkDestroyPipelineLayout(device, layout_, nullptr);
  if (set_layout_) vkDestroyDescriptorSetLayout(device, set_layout_, nullptr);
  if (module_) vkDestroyShaderModule(device, module_, nullptr);
  pipeline_ = VK_NULL_HANDLE;
  layout_ = VK_NULL_HANDLE;
  set_layout_ = VK_NULL_HANDLE;
  module_ = VK_NULL_HANDLE;
}

ComputePipeline& PipelineCache::get(const std::string& name, std::span<const BindingDecl> bindings, uint32_t push_bytes,
                                    std::span<const uint32_t> specialization) {
  auto key = std::make_pair(name, Specialization(specialization.begin(), specialization.end()));
  auto it = pipelines_.find(key);
  if (it == pipelines_.end())
    it = pipelines_.emplace(std::move(key), std::make_unique<ComputePipeline>(context_, name, bindings, push_bytes, specialization))
             .first;
  ComputePipeline& p = *it->second;
  bool same = p.push_constant_bytes() == push_bytes && p.bindings().size() == bindings.size() &&
              std::equal(bindings.begin(), bindings.end(), p.bindings().begin(),
                         [](const BindingDecl& a, const BindingDecl& b) { return a.binding == b.binding && a.type == b.type; });
  if (!same) throw Error(fmt::format("pipeline '{}' requested with a different layout than the one it was created with", name));
  return p;
}

DescriptorAllocator::~DescriptorAllocator() {
  for (VkDescriptorPool p : pools_) vkDestroyDescriptorPool(context_.device(), p, nullptr);
}

VkDescriptorPool DescriptorAllocator::new_pool() {
  const VkDescriptorPoolSize sizes[] = {
      {VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 512},
      {VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, 128},
      {VK_DESCRIPTOR_TYPE_STORAGE_IMAGE, 256},
      {VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER, 128},
      {VK_DESCRIPTOR_TYPE_STORAGE_TEXEL_BUFFER, 128},
  };
  VkDescriptorPoolCreateInfo info{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
  info.maxSets = 256;
  info.poolSizeCount = uint32_t(std::size(sizes));
  info.pPoolSizes = sizes;
  VkDescriptorPool pool;
  SGB_VK_CHECK(vkCreateDescriptorPool(context_.device(), &info, nullptr, &pool));
  pools_.push_back(pool);
  return pool;
}

VkDescriptorSet DescriptorAllocator::allocate(VkDescriptorSetLayout layout) {
  for (;;) {
    if (current_ == pools_.size()) new_pool();
    VkDescriptorSetAllocateInfo info{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO};
    info.descriptorPool = pools_[current_];
    info.descriptorSetCount = 1;
    info.pSetLayouts = &layout;
    VkDescriptorSet set;
    VkResult r = vkAllocateDescriptorSets(context_.device(), &info, &set);
    if (r == VK_SUCCESS) return set;
    if (r != VK_ERROR_OUT_OF_POOL_MEMORY && r != VK_ERROR_FRAGMENTED_POOL) SGB_VK_CHECK(r);
    ++current_;  // this pool is full: move on to the next (or a new) one
  }
}

void DescriptorAllocator::reset() {
  for (VkDescriptorPool p : pools_) SGB_VK_CHECK(vkResetDescriptorPool(context_.device(), p, 0));
  current_ = 0;
}

DescriptorWriter& DescriptorWriter::storage_buffer(uint32_t binding, VkBuffer buffer, VkDeviceSize offset, VkDeviceSize range) {
  entries_.push_back({binding, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, {buffer, offset, range}, {}});
  return *this;
}

DescriptorWriter& DescriptorWriter::uniform_buffer(uint32_t binding, VkBuffer buffer, VkDeviceSize offset, VkDeviceSize range) {
  entries_.push_back({binding, VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, {buffer, offset, range}, {}});
  return *this;
}

DescriptorWriter& DescriptorWriter::storage_image(uint32_t binding, VkImageView view) {
  // The graph puts every image that a shader accesses in VK_IMAGE_LAYOUT_GENERAL (layout_for).
  entries_.push_back({binding, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE, {}, {VK_NULL_HANDLE, view, VK_IMAGE_LAYOUT_GENERAL}});
  return *this;
}

DescriptorWriter& DescriptorWriter::uniform_texel_buffer(uint32_t binding, VkBufferView view) {
  entries_.push_back({binding, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER, {}, {}, view});
  return *this;
}

DescriptorWriter& DescriptorWriter::storage_texel_buffer(uint32_t binding, VkBufferView view) {
  entries_.push_back({binding, VK_DESCRIPTOR_TYPE_STORAGE_TEXEL_BUFFER, {}, {}, view});
  return *this;
}

void DescriptorWriter::write(Context& context, const ComputePipeline& pipeline, VkDescriptorSet set) const {
  std::vector<VkWriteDescriptorSet> writes;
  for (const BindingDecl& decl : pipeline.bindings()) {
    auto it = std::find_if(entries_.begin(), entries_.end(), [&](const Entry& e) { return e.binding == decl.binding; });
    if (it == entries_.end())
      throw Error(fmt::format("pipeline '{}': binding {} is declared but no resource was bound to it", pipeline.name(), decl.binding));
    if (it->type != decl.type)
      throw Error(fmt::format("pipeline '{}': binding {} bound with descriptor type {}, declared {}", pipeline.name(),
                              decl.binding, int(it->type), int(decl.type)));
  }
  for (const Entry& e : entries_) {
    VkWriteDescriptorSet w{VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET};
    w.dstSet = set;
    w.dstBinding = e.binding;
    w.descriptorCount = 1;
    w.descriptorType = e.type;
    if (e.type == VK_DESCRIPTOR_TYPE_STORAGE_IMAGE) w.pImageInfo = &e.image;
    else if (e.type == VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER || e.type == VK_DESCRIPTOR_TYPE_STORAGE_TEXEL_BUFFER)
      w.pTexelBufferView = &e.texel_view;
    else w.pBufferInfo = &e.buffer;
    writes.push_back(w);
  }
  vkUpdateDescriptorSets(context.device(), uint32_t(writes.size()), writes.data(), 0, nullptr);
}

}  // namespace sgb::vk
