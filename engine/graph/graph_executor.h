#pragma once
// Execution phase of the render graph on a Vulkan device: creates (and pools across executions)
// the physical buffers and images of the compiled slots, records each live pass between its
// barriers, a debug label and a pair of timestamps, submits, waits, and reports per-pass GPU and
// CPU times. Every barrier comes from the compiled graph: passes record dispatches and copies only.
#include <vulkan/vulkan.h>

#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "graph/render_graph.h"
#include "vk/commands.h"
#include "vk/context.h"
#include "vk/memory.h"
#include "vk/pipeline.h"
#include "vk/resources.h"

namespace sgb::graph {

// The payload behind imported resources: a persistent buffer or image owned by the caller, and
// how it was last accessed (the executor updates it, so the next graph imports it correctly).
struct ImportedPhysical {
  vk::Buffer* buffer = nullptr;
  vk::Image* image = nullptr;
  Access last_access = Access::None;
};

class PassContext {
 public:
  VkCommandBuffer cmd() const { return cmd_; }
  vk::Context& context() const { return context_; }

  VkBuffer buffer(BufferHandle h) const;
  VkDeviceSize buffer_size(BufferHandle h) const;
  VkImage image(ImageHandle h) const;
  VkImageView view(ImageHandle h) const;

  // Compute helpers: pipeline from the cache, a descriptor set for this execution, dispatch.
  vk::ComputePipeline& pipeline(const std::string& shader, std::span<const vk::BindingDecl> bindings, uint32_t push_bytes,
                                std::span<const uint32_t> specialization = {});
  void bind(const vk::ComputePipeline& pipeline, const vk::DescriptorWriter& writer);
  template <class T>
  void push_constants(const vk::ComputePipeline& pipeline, const T& value) {
    static_assert(std::is_trivially_copyable_v<T>);
    push_constant_bytes(pipeline, &value, sizeof(T));
  }
  void push_constant_bytes(const vk::ComputePipeline& pipeline, const void* data, uint32_t size);
  void dispatch(uint32_t groups_x, uint32_t groups_y = 1, uint32_t groups_z = 1);

 private:
  friend class GraphExecutor;
  PassContext(class GraphExecutor& executor, vk::Context& context, VkCommandBuffer cmd, const Graph& graph, uint32_t pass)
      : executor_(executor), context_(context), cmd_(cmd), graph_(graph), pass_(pass) {}
  void check_declared(ResourceKind kind, uint32_t index, uint32_t graph_id) const;
  GraphExecutor& executor_;
  vk::Context& context_;
  VkCommandBuffer cmd_;
  const Graph& graph_;
  uint32_t pass_;
};

struct PassTiming {
  std::string name;
  double gpu_ms = 0.0;  // between the pass's timestamps (barriers excluded)
  double cpu_ms = 0.0;  // host time spent recording the pass
};

struct ExecutionReport {
  std::vector<PassTiming> passes;     // live passes in execution order
  std::vector<std::string> culled;    // culled pass names
  double gpu_total_ms = 0.0;          // first to last timestamp
  double cpu_record_ms = 0.0;         // compile + recording
  double submit_wait_ms = 0.0;        // host time from submit to fence signalled
  vk::MemoryStats memory;             // allocator statistics after the execution
};

struct ExecutorOptions {
  // Testing only: skip every barrier the graph derived, to prove that synchronization
  // validation catches the hazards the graph prevents.
  bool emit_barriers = true;
};

class GraphExecutor {
 public:
  GraphExecutor(vk::Context& context, vk::Allocator& allocator, vk::PipelineCache& pipelines,
                const ExecutorOptions& options = {});
  ~GraphExecutor();

  // Compiles (if needed) and runs the graph to completion.
  ExecutionReport execute(Graph& graph);

  // After execute(): host pointer to an exported host-visible transient buffer; valid until the
  // next execute().
  const void* mapped(const Graph& graph, BufferHandle h) const;

  vk::Context& context() { return context_; }
  vk::Allocator& allocator() { return allocator_; }

 private:
  friend class PassContext;
  struct PooledBuffer {
    BufferDesc desc;
    VkBufferUsageFlags usage = 0;
    vk::Buffer buffer;
    uint32_t idle_executions = 0;
    bool in_use = false;
  };
  struct PooledImage {
    ImageDesc desc;
    VkImageUsageFlags usage = 0;
    vk::Image image;
    uint32_t idle_executions = 0;
    bool in_use = false;
  };
  void acquire_slots(const Graph& graph, const CompiledGraph& compiled);
  void release_slots();
  void record_barriers(VkCommandBuffer cmd, const Graph& graph, const std::vector<Barrier>& barriers);
  VkBuffer buffer_of(const Graph& graph, uint32_t resource) const;
  VkDeviceSize buffer_size_of(const Graph& graph, uint32_t resource) const;
  const vk::Image& image_of(const Graph& graph, uint32_t resource) const;

  vk::Context& context_;
  vk::Allocator& allocator_;
  vk::PipelineCache& pipelines_;
  ExecutorOptions options_;
  vk::CommandRunner runner_;
  vk::DescriptorAllocator descriptors_;
  std::unique_ptr<vk::TimestampPool> timestamps_;
  std::vector<std::unique_ptr<PooledBuffer>> buffer_pool_;
  std::vector<std::unique_ptr<PooledImage>> image_pool_;
  // Per slot of the current execution: the pooled object serving it.
  std::vector<PooledBuffer*> slot_buffers_;
  std::vector<PooledImage*> slot_images_;
  const CompiledGraph* compiled_ = nullptr;
};

VkFormat to_vk_format(ImageFormat format);

}  // namespace sgb::graph
