#include "graph/graph_executor.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>

#include "vk/check.h"

namespace sgb::graph {

namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

// Pooled transient objects unused for this many executions are destroyed.
constexpr uint32_t kMaxIdleExecutions = 8;

struct StageAccess {
  VkPipelineStageFlags2 stages = 0;
  VkAccessFlags2 accesses = 0;
};

StageAccess to_vk(Access a, bool writes_only) {
  StageAccess s;
  auto add = [&](Access bit, VkPipelineStageFlags2 stage, VkAccessFlags2 access) {
    if (!any(a & bit)) return;
    s.stages |= stage;
    if (!writes_only || has_write(bit)) s.accesses |= access;
  };
  add(Access::StorageRead, VK_PIPELINE_STAGE_2_COMPUTE_SHADER_BIT, VK_ACCESS_2_SHADER_STORAGE_READ_BIT);
  add(Access::StorageWrite, VK_PIPELINE_STAGE_2_COMPUTE_SHADER_BIT, VK_ACCESS_2_SHADER_STORAGE_WRITE_BIT);
  add(Access::UniformRead, VK_PIPELINE_STAGE_2_COMPUTE_SHADER_BIT, VK_ACCESS_2_UNIFORM_READ_BIT);
  add(Access::SampledRead, VK_PIPELINE_STAGE_2_COMPUTE_SHADER_BIT, VK_ACCESS_2_SHADER_SAMPLED_READ_BIT);
  add(Access::TransferRead, VK_PIPELINE_STAGE_2_ALL_TRANSFER_BIT, VK_ACCESS_2_TRANSFER_READ_BIT);
  add(Access::TransferWrite, VK_PIPELINE_STAGE_2_ALL_TRANSFER_BIT, VK_ACCESS_2_TRANSFER_WRITE_BIT);
  add(Access::HostRead, VK_PIPELINE_STAGE_2_HOST_BIT, VK_ACCESS_2_HOST_READ_BIT);
  add(Access::HostWrite, VK_PIPELINE_STAGE_2_HOST_BIT, VK_ACCESS_2_HOST_WRITE_BIT);
  return s;
}

VkBufferUsageFlags buffer_usage(Access a) {
  VkBufferUsageFlags u = 0;
  if (any(a & (Access::StorageRead | Access::StorageWrite))) u |= VK_BUFFER_USAGE_STORAGE_BUFFER_BIT;
  if (any(a & Access::UniformRead)) u |= VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT;
  if (any(a & Access::TransferRead)) u |= VK_BUFFER_USAGE_TRANSFER_SRC_BIT;
  if (any(a & Access::TransferWrite)) u |= VK_BUFFER_USAGE_TRANSFER_DST_BIT;
  return u ? u : VkBufferUsageFlags(VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
}

VkImageUsageFlags image_usage(Access a) {
  VkImageUsageFlags u = 0;
  if (any(a & (Access::StorageRead | Access::StorageWrite))) u |= VK_IMAGE_USAGE_STORAGE_BIT;
  if (any(a & Access::SampledRead)) u |= VK_IMAGE_USAGE_SAMPLED_BIT;
  if (any(a & Access::TransferRead)) u |= VK_IMAGE_USAGE_TRANSFER_SRC_BIT;
  if (any(a & Access::TransferWrite)) u |= VK_IMAGE_USAGE_TRANSFER_DST_BIT;
  return u ? u : VkImageUsageFlags(VK_IMAGE_USAGE_STORAGE_BIT);
}

VkImageLayout to_vk_layout(ImageLayout l) {
  switch (l) {
    case ImageLayout::Undefined:
      return VK_IMAGE_LAYOUT_UNDEFINED;
    case ImageLayout::General:
      return VK_IMAGE_LAYOUT_GENERAL;
    case ImageLayout::TransferSrc:
      return VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL;
    case ImageLayout::TransferDst:
      return VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL;
  }
  return VK_IMAGE_LAYOUT_GENERAL;
}

}  // namespace

VkFormat to_vk_format(ImageFormat f) {
  switch (f) {
    case ImageFormat::RGBA32F:
      return VK_FORMAT_R32G32B32A32_SFLOAT;
    case ImageFormat::RGBA16F:
      return VK_FORMAT_R16G16B16A16_SFLOAT;
    case ImageFormat::RG32F:
      return VK_FORMAT_R32G32_SFLOAT;
    case ImageFormat::R32F:
      return VK_FORMAT_R32_SFLOAT;
    case ImageFormat::R32UI:
      return VK_FORMAT_R32_UINT;
    case ImageFormat::RGBA8:
      return VK_FORMAT_R8G8B8A8_UNORM;
    case ImageFormat::RGBA32UI:
      return VK_FORMAT_R32G32B32A32_UINT;
  }
  throw Error("unknown ImageFormat");
}

// ---- PassContext ------------------------------------------------------------------------------

void PassContext::check_declared(ResourceKind kind, uint32_t index, uint32_t graph_id) const {
  const PassInfo& p = graph_.passes()[pass_];
  if (graph_id != graph_.id() || index >= graph_.resources().size())
    throw Error(fmt::format("pass '{}': stale resource handle used while recording", p.name));
  for (const AccessDecl& a : p.accesses)
    if (a.kind == kind && a.resource == index) return;
  throw Error(fmt::format("pass '{}' uses resource '{}' that it did not declare in its setup; declare it with read() or "
                          "write() so that the graph can order and synchronize it",
                          p.name, graph_.resources()[index].name));
}

VkBuffer PassContext::buffer(BufferHandle h) const {
  check_declared(ResourceKind::Buffer, h.index, h.graph_id);
  return executor_.buffer_of(graph_, h.index);
}

VkDeviceSize PassContext::buffer_size(BufferHandle h) const {
  check_declared(ResourceKind::Buffer, h.index, h.graph_id);
  return executor_.buffer_size_of(graph_, h.index);
}

VkImage PassContext::image(ImageHandle h) const {
  check_declared(ResourceKind::Image, h.index, h.graph_id);
  return executor_.image_of(graph_, h.index).handle();
}

VkImageView PassContext::view(ImageHandle h) const {
  check_declared(ResourceKind::Image, h.index, h.graph_id);
  return executor_.image_of(graph_, h.index).view();
}

vk::ComputePipeline& PassContext::pipeline(const std::string& shader, std::span<const vk::BindingDecl> bindings,
                                           uint32_t push_bytes, std::span<const uint32_t> specialization) {
  return executor_.pipelines_.get(shader, bindings, push_bytes, specialization);
}

void PassContext::bind(const vk::ComputePipeline& pipeline, const vk::DescriptorWriter& writer) {
  VkDescriptorSet set = executor_.descriptors_.allocate(pipeline.set_layout());
  writer.write(context_, pipeline, set);
  vkCmdBindPipeline(cmd_, VK_PIPELINE_BIND_POINT_COMPUTE, pipeline.pipeline());
  vkCmdBindDescriptorSets(cmd_, VK_PIPELINE_BIND_POINT_COMPUTE, pipeline.layout(), 0, 1, &set, 0, nullptr);
}

void PassContext::push_constant_bytes(const vk::ComputePipeline& pipeline, const void* data, uint32_t size) {
  if (size != pipeline.push_constant_bytes())
    throw Error(fmt::format("pass '{}': {} bytes of push constants for pipeline '{}', which declares {}",
                            graph_.passes()[pass_].name, size, pipeline.name(), pipeline.push_constant_bytes()));
  vkCmdPushConstants(cmd_, pipeline.layout(), VK_SHADER_STAGE_COMPUTE_BIT, 0, size, data);
}

void PassContext::dispatch(uint32_t x, uint32_t y, uint32_t z) {
  const auto& limits = context_.properties().limits;
  if (x > limits.maxComputeWorkGroupCount[0] || y > limits.maxComputeWorkGroupCount[1] || z > limits.maxComputeWorkGroupCount[2])
    throw Error(fmt::format("pass '{}': dispatch of {}x{}x{} groups exceeds the device limit {}x{}x{}", graph_.passes()[pass_].name,
                            x, y, z, limits.maxComputeWorkGroupCount[0], limits.maxComputeWorkGroupCount[1],
                            limits.maxComputeWorkGroupCount[2]));
  if (x && y && z) vkCmdDispatch(cmd_, x, y, z);
}

// ---- GraphExecutor ----------------------------------------------------------------------------

GraphExecutor::GraphExecutor(vk::Context& context, vk::Allocator& allocator, vk::PipelineCache& pipelines,
                             const ExecutorOptions& options)
    : context_(context), allocator_(allocator), pipelines_(pipelines), options_(options), runner_(context), descriptors_(context) {}

GraphExecutor::~GraphExecutor() = default;

namespace {

// A free pooled object with this description and at least these usage flags, else a new one
// made by `create`. Pooled objects of the current execution are marked in use.
template <class Pooled, class Desc, class Flags, class Create>
Pooled* acquire(std::vector<std::unique_ptr<Pooled>>& pool, const Desc& desc, Flags usage, Create&& create) {
  for (auto& p : pool) {
    if (!p->in_use && p->desc == desc && (p->usage & usage) == usage) {
      p->in_use = true;
      return p.get();
    }
  }
  auto p = std::make_unique<Pooled>();
  p->desc = desc;
  p->usage = usage;
  create(*p);
  p->in_use = true;
  pool.push_back(std::move(p));
  return pool.back().get();
}

}  // namespace

void GraphExecutor::acquire_slots(const Graph& graph, const CompiledGraph& compiled) {
  slot_buffers_.assign(compiled.slots.size(), nullptr);
  slot_images_.assign(compiled.slots.size(), nullptr);
  for (size_t s = 0; s < compiled.slots.size(); ++s) {
    const PhysicalSlot& slot = compiled.slots[s];
    const std::string& name = graph.resources()[slot.occupants.front()].name;
    if (slot.kind == ResourceKind::Buffer) {
      const BufferDesc& d = slot.buffer;
      slot_buffers_[s] = acquire(buffer_pool_, d, buffer_usage(slot.usage), [&](PooledBuffer& p) {
        p.buffer = vk::Buffer(context_, allocator_, d.size_bytes, p.usage,
                              d.host_visible ? vk::MemoryUsage::Readback : vk::MemoryUsage::DeviceLocal, name);
      });
    } else {
      const ImageDesc& d = slot.image;
      slot_images_[s] = acquire(image_pool_, d, image_usage(slot.usage), [&](PooledImage& p) {
        p.image = vk::Image(context_, allocator_, d.width, d.height, to_vk_format(d.format), p.usage, name);
      });
    }
  }
}

void GraphExecutor::release_slots() {
  auto age = [](auto& pool) {
    for (auto& p : pool) p->idle_executions = p->in_use ? 0 : p->idle_executions + 1;
    std::erase_if(pool, [](auto& p) { return !p->in_use && p->idle_executions > kMaxIdleExecutions; });
    for (auto& p : pool) p->in_use = false;
  };
  age(buffer_pool_);
  age(image_pool_);
}

VkBuffer GraphExecutor::buffer_of(const Graph& graph, uint32_t resource) const {
  const ResourceInfo& r = graph.resources()[resource];
  if (r.imported) return r.physical->buffer->handle();
  int32_t slot = compiled_->slot_of[resource];
  return slot_buffers_.at(size_t(slot))->buffer.handle();
}

VkDeviceSize GraphExecutor::buffer_size_of(const Graph& graph, uint32_t resource) const {
  return graph.resources()[resource].buffer.size_bytes;
}

const vk::Image& GraphExecutor::image_of(const Graph& graph, uint32_t resource) const {
  const ResourceInfo& r = graph.resources()[resource];
  if (r.imported) return *r.physical->image;
  int32_t slot = compiled_->slot_of[resource];
  return slot_images_.at(size_t(slot))->image;
}

const void* GraphExecutor::mapped(const Graph& graph, BufferHandle h) const {
  if (!compiled_ || h.graph_id != graph.id() || h.index >= graph.resources().size())
    throw Error("GraphExecutor::mapped: stale handle or the graph was not executed");
  const ResourceInfo& r = graph.resources()[h.index];
  if (!r.exported || !r.buffer.host_visible)
    throw Error(fmt::format("resource '{}' is not an exported host-visible buffer: export it with Access::HostRead", r.name));
  const void* p = r.imported ? r.physical->buffer->mapped() : slot_buffers_.at(size_t(compiled_->slot_of[h.index]))->buffer.mapped();
  if (!p) throw Error(fmt::format("resource '{}' has no host mapping", r.name));
  return p;
}

void GraphExecutor::record_barriers(VkCommandBuffer cmd, const Graph& graph, const std::vector<Barrier>& barriers) {
  if (!options_.emit_barriers || barriers.empty()) return;
  std::vector<VkBufferMemoryBarrier2> buffer_barriers;
  std::vector<VkImageMemoryBarrier2> image_barriers;
  for (const Barrier& b : barriers) {
    StageAccess src = to_vk(b.src, true);
    StageAccess dst = to_vk(b.dst, false);
    // An execution dependency only (write-after-read) needs no access masks, unless the image
    // changes layout: the transition writes the image and must be made visible to dst.
    const bool layout_change = b.kind == ResourceKind::Image && b.old_layout != b.new_layout;
    if (!b.memory && !layout_change) {
      src.accesses = 0;
      dst.accesses = 0;
    }
    if (src.stages == 0) src.stages = VK_PIPELINE_STAGE_2_NONE;
    if (b.kind == ResourceKind::Buffer) {
      VkBufferMemoryBarrier2 bb{VK_STRUCTURE_TYPE_BUFFER_MEMORY_BARRIER_2};
      bb.srcStageMask = src.stages;
      bb.srcAccessMask = src.accesses;
      bb.dstStageMask = dst.stages;
      bb.dstAccessMask = dst.accesses;
      bb.srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
      bb.dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
      bb.buffer = buffer_of(graph, b.resource);
      bb.offset = 0;
      bb.size = VK_WHOLE_SIZE;
      buffer_barriers.push_back(bb);
    } else {
      // The graph chose the layouts: GENERAL for storage access, transfer layouts for copies.
      VkImageMemoryBarrier2 ib{VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER_2};
      ib.srcStageMask = src.stages;
      ib.srcAccessMask = src.accesses;
      ib.dstStageMask = dst.stages;
      ib.dstAccessMask = dst.accesses;
      ib.oldLayout = to_vk_layout(b.old_layout);
      ib.newLayout = to_vk_layout(b.new_layout);
      ib.srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
      ib.dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
      ib.image = image_of(graph, b.resource).handle();
      ib.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
      image_barriers.push_back(ib);
    }
  }
  VkDependencyInfo dep{VK_STRUCTURE_TYPE_DEPENDENCY_INFO};
  dep.bufferMemoryBarrierCount = uint32_t(buffer_barriers.size());
  dep.pBufferMemoryBarriers = buffer_barriers.data();
  dep.imageMemoryBarrierCount = uint32_t(image_barriers.size());
  dep.pImageMemoryBarriers = image_barriers.data();
  vkCmdPipelineBarrier2(cmd, &dep);
}

ExecutionReport GraphExecutor::execute(Graph& graph) {
  auto t_record = Clock::now();
  const CompiledGraph& compiled = graph.compile();
  compiled_ = &compiled;
  for (const ResourceInfo& r : graph.resources()) {
    if (!r.imported) continue;
    bool ok = r.kind == ResourceKind::Buffer ? (r.physical && r.physical->buffer && r.physical->buffer->valid())
                                             : (r.physical && r.physical->image && r.physical->image->valid());
    if (!ok) throw Error(fmt::format("imported resource '{}' has no physical {} behind it", r.name,
                                     r.kind == ResourceKind::Buffer ? "buffer" : "image"));
  }
  acquire_slots(graph, compiled);

  ExecutionReport report;
  const uint32_t stamps = uint32_t(compiled.order.size()) * 2;
  const bool timing = context_.timestamps_supported() && stamps > 0;
  if (timing && (!timestamps_ || timestamps_->capacity() < stamps))
    timestamps_ = std::make_unique<vk::TimestampPool>(context_, std::max<uint32_t>(stamps, 64));

  descriptors_.reset();
  VkCommandBuffer cmd = runner_.begin();
  if (timing) timestamps_->reset(cmd, stamps);
  try {
    for (size_t i = 0; i < compiled.order.size(); ++i) {
      const CompiledPass& cp = compiled.order[i];
      const PassInfo& pass = graph.passes()[cp.pass];
      auto t_pass = Clock::now();
      context_.begin_label(cmd, pass.name.c_str());
      record_barriers(cmd, graph, cp.barriers);
      if (timing) timestamps_->write(cmd, uint32_t(2 * i));
      if (pass.execute) {
        PassContext ctx(*this, context_, cmd, graph, cp.pass);
        pass.execute(ctx);
      }
      if (timing) timestamps_->write(cmd, uint32_t(2 * i + 1));
      context_.end_label(cmd);
      report.passes.push_back({pass.name, 0.0, ms_since(t_pass)});
    }
    record_barriers(cmd, graph, compiled.final_barriers);
  } catch (...) {
    // Leave the runner reusable: finish the recording without submitting it. Its result is
    // not checked on purpose: the error being propagated is the one to report.
    (void)vkEndCommandBuffer(cmd);
    release_slots();
    throw;
  }
  report.cpu_record_ms = ms_since(t_record);

  auto t_submit = Clock::now();
  try {
    runner_.submit_and_wait();
  } catch (...) {
    release_slots();
    throw;
  }
  report.submit_wait_ms = ms_since(t_submit);

  if (timing) {
    std::vector<uint64_t> ticks = timestamps_->read(stamps);
    const double ns = context_.timestamp_period_ns();
    for (size_t i = 0; i < report.passes.size(); ++i)
      report.passes[i].gpu_ms = double(ticks[2 * i + 1] - ticks[2 * i]) * ns * 1e-6;
    report.gpu_total_ms = double(ticks[stamps - 1] - ticks[0]) * ns * 1e-6;
  }
  for (uint32_t p : compiled.culled) report.culled.push_back(graph.passes()[p].name);

  // Record how imported resources were left, so that the next graph imports them correctly.
  // A pass may declare several accesses to one resource: its last access is their union.
  std::vector<Access> last(graph.resources().size(), Access::None);
  std::vector<size_t> last_pass(graph.resources().size(), SIZE_MAX);
  for (size_t i = 0; i < compiled.order.size(); ++i) {
    for (const AccessDecl& a : graph.passes()[compiled.order[i].pass].accesses) {
      if (!graph.resources()[a.resource].imported) continue;
      last[a.resource] = last_pass[a.resource] == i ? last[a.resource] | a.access : a.access;
      last_pass[a.resource] = i;
    }
  }
  for (uint32_t r = 0; r < graph.resources().size(); ++r) {
    const ResourceInfo& info = graph.resources()[r];
    if (!info.imported || !info.physical) continue;
    Access then = info.exported ? info.export_access : last[r];
    if (any(then)) info.physical->last_access = then;
  }
  release_slots();
  report.memory = allocator_.stats();
  return report;
}

}  // namespace sgb::graph
