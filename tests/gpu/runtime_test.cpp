// The Vulkan runtime on a real device (lavapipe in CI): device selection, the allocator,
// buffers, submission through the graph, upload and readback, timing, and the validation and
// synchronization-validation plumbing (including a test that proves they catch real errors).
#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>
#include <numeric>

#include "graph/graph_executor.h"
#include "gpu_test_support.h"
#include "passes/copy_passes.h"
#include "vk/check.h"
#include "vk/memory.h"
#include "vk/resources.h"

namespace sgb {
namespace {

using namespace graph;
using test::GpuTest;

TEST_F(GpuTest, SelectsAComputeCapableVulkan13Device) {
  EXPECT_NE(context->device(), VK_NULL_HANDLE);
  EXPECT_GE(context->device_info().api_version, VK_API_VERSION_1_3);
  EXPECT_TRUE(context->timestamps_supported());
  EXPECT_GT(context->timestamp_period_ns(), 0.0);
}

TEST(DeviceSelection, CpuPreferenceGivesTheCpuDevice) {
  vk::ContextOptions o = test::validated_options();
  o.device = vk::DevicePreference::Cpu;
  o.allow_environment_override = false;
  vk::Context c(o);
  EXPECT_TRUE(c.is_cpu_device()) << c.device_info().name;
  EXPECT_EQ(c.validation_message_count(), 0u) << test::describe_messages(c);
}

TEST(DeviceSelection, EnvironmentVariableOverridesTheOption) {
  ::setenv("SGB_DEVICE", "cpu", 1);
  vk::ContextOptions o = test::validated_options();
  o.device = vk::DevicePreference::Gpu;  // would fail on a machine without a GPU
  std::unique_ptr<vk::Context> c;
  EXPECT_NO_THROW(c = std::make_unique<vk::Context>(o));
  ::unsetenv("SGB_DEVICE");
  ASSERT_TRUE(c);
  EXPECT_TRUE(c->is_cpu_device());
}

TEST(DeviceSelection, NoMatchingDeviceListsTheDevicesFound) {
  vk::ContextOptions o;
  o.device_name = "no-such-device-xyz";
  o.allow_environment_override = false;
  try {
    vk::Context c(o);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    std::string m = e.what();
    EXPECT_NE(m.find("no Vulkan device fits"), std::string::npos) << m;
    EXPECT_NE(m.find("Devices found"), std::string::npos) << m;
    EXPECT_NE(m.find("no-such-device-xyz"), std::string::npos) << m;
    // Every device the loader reports is named in the message.
    for (const vk::DeviceInfo& d : vk::Context::enumerate_devices()) EXPECT_NE(m.find(d.name), std::string::npos) << m;
  }
}

TEST(VkCheck, FailureNamesTheCallAndTheResult) {
  try {
    SGB_VK_CHECK(VK_ERROR_OUT_OF_DEVICE_MEMORY);
    FAIL();
  } catch (const Error& e) {
    std::string m = e.what();
    EXPECT_NE(m.find("VK_ERROR_OUT_OF_DEVICE_MEMORY"), std::string::npos) << m;
    EXPECT_NE(m.find("runtime_test.cpp"), std::string::npos) << m;
  }
}

TEST_F(GpuTest, AllocatorSubAllocatesAlignedAndCoalescesOnFree) {
  vk::Allocator allocator(*context);
  std::vector<vk::Buffer> buffers;
  for (int i = 0; i < 16; ++i)
    buffers.emplace_back(*context, allocator, 1000 + i * 100, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, vk::MemoryUsage::DeviceLocal,
                         "alloc-test");
  vk::MemoryStats s = allocator.stats();
  EXPECT_EQ(s.blocks, 1u) << "small buffers share one block";
  EXPECT_GE(s.used_bytes, 16u * 1000);
  buffers.clear();
  s = allocator.stats();
  EXPECT_EQ(s.used_bytes, 0u);
  // After everything was freed the block is one free range again: a block-sized-ish request fits.
  vk::Buffer big(*context, allocator, vk::Allocator::kBlockSize / 2, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT,
                 vk::MemoryUsage::DeviceLocal, "alloc-big");
  EXPECT_EQ(allocator.stats().blocks, 1u);
  allocator.trim();
}

TEST_F(GpuTest, LargeRequestsGetTheirOwnBlockAndReturnIt) {
  vk::Allocator allocator(*context);
  {
    vk::Buffer b(*context, allocator, vk::Allocator::kBlockSize + 4096, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT,
                 vk::MemoryUsage::DeviceLocal, "dedicated");
    EXPECT_EQ(allocator.stats().blocks, 1u);
    EXPECT_GE(allocator.stats().reserved_bytes, vk::Allocator::kBlockSize + 4096);
  }
  EXPECT_EQ(allocator.stats().blocks, 0u);
  EXPECT_EQ(allocator.stats().reserved_bytes, 0u);
}

TEST_F(GpuTest, UploadThenReadbackThroughTheGraphRoundTrips) {
  vk::Allocator allocator(*context);
  vk::PipelineCache pipelines(*context);
  GraphExecutor executor(*context, allocator, pipelines);
  const size_t n = 10000;
  std::vector<uint32_t> data(n);
  std::iota(data.begin(), data.end(), 7u);
  vk::Buffer staging(*context, allocator, n * 4, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, vk::MemoryUsage::Upload, "staging");
  std::memcpy(staging.mapped(), data.data(), n * 4);
  vk::Buffer device(*context, allocator, n * 4, VK_BUFFER_USAGE_TRANSFER_DST_BIT | VK_BUFFER_USAGE_TRANSFER_SRC_BIT,
                    vk::MemoryUsage::DeviceLocal, "device");
  ImportedPhysical staging_phys{&staging, nullptr, Access::HostWrite};
  ImportedPhysical device_phys{&device, nullptr, Access::None};

  Graph g;
  BufferHandle src = g.import("staging", BufferDesc{n * 4, true}, &staging_phys, Access::HostWrite);
  BufferHandle dst = g.import("device", BufferDesc{n * 4, false}, &device_phys, Access::None);
  dst = passes::add_upload_pass(g, "upload", src, dst);
  BufferHandle back = passes::add_buffer_readback_pass(g, "readback", dst);
  ExecutionReport report = executor.execute(g);
  const auto* out = static_cast<const uint32_t*>(executor.mapped(g, back));
  for (size_t i = 0; i < n; ++i) ASSERT_EQ(out[i], data[i]) << "at " << i;
  ASSERT_EQ(report.passes.size(), 2u);
  EXPECT_EQ(report.passes[0].name, "upload");
  EXPECT_EQ(report.passes[1].name, "readback");
  for (const PassTiming& t : report.passes) {
    EXPECT_GE(t.gpu_ms, 0.0);
    EXPECT_GE(t.cpu_ms, 0.0);
  }
  // The executor recorded how the imported buffer was left, for the next graph.
  EXPECT_EQ(device_phys.last_access, Access::TransferRead);
}

TEST_F(GpuTest, TransientResourcesArePooledAcrossExecutions) {
  vk::Allocator allocator(*context);
  vk::PipelineCache pipelines(*context);
  GraphExecutor executor(*context, allocator, pipelines);
  vk::Buffer staging(*context, allocator, 256, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, vk::MemoryUsage::Upload, "staging");
  std::memset(staging.mapped(), 0xab, 256);
  ImportedPhysical phys{&staging, nullptr, Access::HostWrite};
  uint64_t used_after_first = 0;
  for (int i = 0; i < 5; ++i) {
    Graph g;
    BufferHandle src = g.import("staging", BufferDesc{256, true}, &phys, Access::HostWrite);
    BufferHandle back = passes::add_buffer_readback_pass(g, "readback", src);
    executor.execute(g);
    EXPECT_EQ(static_cast<const uint8_t*>(executor.mapped(g, back))[255], 0xab);
    if (i == 0) used_after_first = allocator.stats().used_bytes;
    EXPECT_EQ(allocator.stats().used_bytes, used_after_first) << "execution " << i << " allocated again";
  }
}

TEST_F(GpuTest, UsingAnUndeclaredResourceWhileRecordingIsAnError) {
  vk::Allocator allocator(*context);
  vk::PipelineCache pipelines(*context);
  GraphExecutor executor(*context, allocator, pipelines);
  Graph g;
  BufferHandle a, b;
  g.add_pass("writer-a", [&](PassBuilder& pb) {
    a = pb.write(pb.create("a", BufferDesc{64, false}), Access::TransferWrite);
    return [=](PassContext& ctx) { vkCmdFillBuffer(ctx.cmd(), ctx.buffer(a), 0, VK_WHOLE_SIZE, 1); };
  });
  g.add_pass("sneaky", [&](PassBuilder& pb) {
    b = pb.write(pb.create("b", BufferDesc{64, false}), Access::TransferWrite);
    // Touches "a" without declaring it: the graph could not have synchronized that.
    return [=](PassContext& ctx) { (void)ctx.buffer(a); };
  });
  passes::add_buffer_readback_pass(g, "readback-a", a);
  passes::add_buffer_readback_pass(g, "readback-b", b);
  try {
    executor.execute(g);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    std::string m = e.what();
    EXPECT_NE(m.find("'sneaky'"), std::string::npos) << m;
    EXPECT_NE(m.find("'a'"), std::string::npos) << m;
  }
  // The executor stays usable after a failed recording.
  Graph g2;
  BufferHandle c;
  g2.add_pass("fill", [&](PassBuilder& pb) {
    c = pb.write(pb.create("c", BufferDesc{64, false}), Access::TransferWrite);
    return [=](PassContext& ctx) { vkCmdFillBuffer(ctx.cmd(), ctx.buffer(c), 0, VK_WHOLE_SIZE, 0x01020304u); };
  });
  BufferHandle back = passes::add_buffer_readback_pass(g2, "readback-c", c);
  executor.execute(g2);
  EXPECT_EQ(static_cast<const uint32_t*>(executor.mapped(g2, back))[15], 0x01020304u);
}

// Synchronization validation on a small graph: the graph's barriers leave nothing to report.
class SyncValidatedTest : public GpuTest {
 protected:
  bool synchronization_validation() const override { return true; }
};

// A write-then-read chain of compute-free transfer passes: fill, copy, readback.
void run_chain(GraphExecutor& executor, BufferHandle* out_handle, Graph& g) {
  BufferHandle a, a2, b;
  g.add_pass("fill", [&](PassBuilder& pb) {
    a = pb.write(pb.create("a", BufferDesc{4096, false}), Access::TransferWrite);
    return [=](PassContext& ctx) { vkCmdFillBuffer(ctx.cmd(), ctx.buffer(a), 0, VK_WHOLE_SIZE, 0x11111111u); };
  });
  g.add_pass("copy", [&](PassBuilder& pb) {
    BufferHandle src = pb.read(a, Access::TransferRead);
    b = pb.write(pb.create("b", BufferDesc{4096, false}), Access::TransferWrite);
    return [=](PassContext& ctx) {
      VkBufferCopy region{0, 0, 4096};
      vkCmdCopyBuffer(ctx.cmd(), ctx.buffer(src), ctx.buffer(b), 1, &region);
    };
  });
  g.add_pass("overwrite-source", [&](PassBuilder& pb) {
    // Write-after-read on "a": must wait for "copy".
    a2 = pb.write(a, Access::TransferWrite);
    return [=, a2 = a2](PassContext& ctx) { vkCmdFillBuffer(ctx.cmd(), ctx.buffer(a2), 0, VK_WHOLE_SIZE, 0x22222222u); };
  });
  passes::add_buffer_readback_pass(g, "readback-a", a2);
  *out_handle = passes::add_buffer_readback_pass(g, "readback-b", b);
  executor.execute(g);
}

TEST_F(SyncValidatedTest, GraphBarriersSatisfySynchronizationValidation) {
  vk::Allocator allocator(*context);
  vk::PipelineCache pipelines(*context);
  GraphExecutor executor(*context, allocator, pipelines);
  Graph g;
  BufferHandle b;
  run_chain(executor, &b, g);
  EXPECT_EQ(static_cast<const uint32_t*>(executor.mapped(g, b))[1000], 0x11111111u)
      << "the copy saw the second fill: the write-after-read was not ordered";
}

TEST(SynchronizationValidation, CatchesTheHazardsWhenBarriersAreSkipped) {
  // The same graph with the executor told to skip every barrier: the checker must object, or the
  // test above proves nothing.
  vk::Context c(test::validated_options(true));
  vk::Allocator allocator(c);
  vk::PipelineCache pipelines(c);
  GraphExecutor executor(c, allocator, pipelines, ExecutorOptions{false});
  Graph g;
  BufferHandle b;
  run_chain(executor, &b, g);
  bool hazard = false;
  for (const vk::ValidationMessage& m : c.validation_messages())
    hazard = hazard || m.id_name.find("SYNC-HAZARD") != std::string::npos;
  EXPECT_TRUE(hazard) << "synchronization validation reported no hazard; messages:\n" << test::describe_messages(c);
}

}  // namespace
}  // namespace sgb
