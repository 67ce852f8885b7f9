#pragma once
// Command recording and submission on the compute queue, and timestamp queries.
#include <vulkan/vulkan.h>

#include <cstdint>
#include <vector>

namespace sgb::vk {

class Context;

// One primary command buffer with its pool and fence: begin(), record, submit_and_wait().
// Reusable: begin() resets the previous recording (the fence was waited on).
class CommandRunner {
 public:
  explicit CommandRunner(Context& context);
  ~CommandRunner();
  CommandRunner(const CommandRunner&) = delete;
  CommandRunner& operator=(const CommandRunner&) = delete;

  VkCommandBuffer begin();
  // Ends recording, submits to the compute queue and waits for completion.
  void submit_and_wait();

 private:
  Context& context_;
  VkCommandPool pool_ = VK_NULL_HANDLE;
  VkCommandBuffer cmd_ = VK_NULL_HANDLE;
  VkFence fence_ = VK_NULL_HANDLE;
  bool recording_ = false;
};

// A pool of timestamp queries, reset in the command buffer before use.
class TimestampPool {
 public:
  TimestampPool(Context& context, uint32_t capacity);
  ~TimestampPool();
  TimestampPool(const TimestampPool&) = delete;
  TimestampPool& operator=(const TimestampPool&) = delete;

  uint32_t capacity() const { return capacity_; }
  void reset(VkCommandBuffer cmd, uint32_t count);
  void write(VkCommandBuffer cmd, uint32_t index);
  // Ticks of the first `count` queries (waits for them); masked to the valid bits.
  std::vector<uint64_t> read(uint32_t count);

 private:
  Context& context_;
  VkQueryPool pool_ = VK_NULL_HANDLE;
  uint32_t capacity_ = 0;
};

}  // namespace sgb::vk
