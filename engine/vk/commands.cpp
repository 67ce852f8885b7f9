#include "vk/commands.h"

#include <fmt/format.h>

#include "vk/check.h"
#include "vk/context.h"

namespace sgb::vk {

CommandRunner::CommandRunner(Context& context) : context_(context) {
  VkCommandPoolCreateInfo pool_info{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
  pool_info.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
  pool_info.queueFamilyIndex = context.queue_family();
  SGB_VK_CHECK(vkCreateCommandPool(context.device(), &pool_info, nullptr, &pool_));
  VkCommandBufferAllocateInfo alloc{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
  alloc.commandPool = pool_;
  alloc.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
  alloc.commandBufferCount = 1;
  SGB_VK_CHECK(vkAllocateCommandBuffers(context.device(), &alloc, &cmd_));
  VkFenceCreateInfo fence_info{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
  SGB_VK_CHECK(vkCreateFence(context.device(), &fence_info, nullptr, &fence_));
}

CommandRunner::~CommandRunner() {
  if (fence_) vkDestroyFence(context_.device(), fence_, nullptr);
  if (pool_) vkDestroyCommandPool(context_.device(), pool_, nullptr);
}

VkCommandBuffer CommandRunner::begin() {
  SGB_VK_CHECK(vkResetCommandBuffer(cmd_, 0));
  VkCommandBufferBeginInfo info{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
  info.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
  SGB_VK_CHECK(vkBeginCommandBuffer(cmd_, &info));
  recording_ = true;
  return cmd_;
}

void CommandRunner::submit_and_wait() {
  if (!recording_) throw Error("CommandRunner::submit_and_wait called without begin()");
  recording_ = false;
  SGB_VK_CHECK(vkEndCommandBuffer(cmd_));
  VkCommandBufferSubmitInfo cmd_info{VK_STRUCTURE_TYPE_COMMAND_BUFFER_SUBMIT_INFO};
  cmd_info.commandBuffer = cmd_;
  VkSubmitInfo2 submit{VK_STRUCTURE_TYPE_SUBMIT_INFO_2};
  submit.commandBufferInfoCount = 1;
  submit.pCommandBufferInfos = &cmd_info;
  SGB_VK_CHECK(vkResetFences(context_.device(), 1, &fence_));
  SGB_VK_CHECK(vkQueueSubmit2(context_.queue(), 1, &submit, fence_));
  SGB_VK_CHECK(vkWaitForFences(context_.device(), 1, &fence_, VK_TRUE, UINT64_MAX));
}

TimestampPool::TimestampPool(Context& context, uint32_t capacity) : context_(context), capacity_(capacity) {
  VkQueryPoolCreateInfo info{VK_STRUCTURE_TYPE_QUERY_POOL_CREATE_INFO};
  info.queryType = VK_QUERY_TYPE_TIMESTAMP;
  info.queryCount = capacity;
  SGB_VK_CHECK(vkCreateQueryPool(context.device(), &info, nullptr, &pool_));
}

TimestampPool::~TimestampPool() {
  if (pool_) vkDestroyQueryPool(context_.device(), pool_, nullptr);
}

void TimestampPool::reset(VkCommandBuffer cmd, uint32_t count) {
  if (count > capacity_) throw Error(fmt::format("timestamp pool: {} queries requested, capacity {}", count, capacity_));
  if (count) vkCmdResetQueryPool(cmd, pool_, 0, count);
}

void TimestampPool::write(VkCommandBuffer cmd, uint32_t index) {
  // ALL_COMMANDS: the stamp is taken once every earlier command has completed, so that the
  // interval between two stamps is the time of the commands between them.
  vkCmdWriteTimestamp2(cmd, VK_PIPELINE_STAGE_2_ALL_COMMANDS_BIT, pool_, index);
}

std::vector<uint64_t> TimestampPool::read(uint32_t count) {
  std::vector<uint64_t> ticks(count);
  if (count == 0) return ticks;
  SGB_VK_CHECK(vkGetQueryPoolResults(context_.device(), pool_, 0, count, count * sizeof(uint64_t), ticks.data(),
                                     sizeof(uint64_t), VK_QUERY_RESULT_64_BIT | VK_QUERY_RESULT_WAIT_BIT));
  for (uint64_t& t : ticks) t &= context_.timestamp_mask();
  return ticks;
}

}  // namespace sgb::vk
