#include "bake/device_visibility.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numbers>

#include "bake/visibility.h"
#include "core/error.h"
#include "passes/copy_passes.h"

namespace sgb::bake {

using namespace graph;

gpu::BakeVisibilityParams bake_visibility_params(uint32_t vertex_count, uint32_t r, uint32_t rv) {
  check_visibility_resolution(r, rv);
  if (rv > SGB_BAKE_VISIBILITY_MAX_RESOLUTION)
    throw InputError(fmt::format("bake-visibility: visibility resolution {} is above the device pass's {} (its "
                                 "texel lists live in shared memory); use {} or less, or the host SSDF "
                                 "(bake/visibility.h)",
                                 rv, SGB_BAKE_VISIBILITY_MAX_RESOLUTION, SGB_BAKE_VISIBILITY_MAX_RESOLUTION));
  if (vertex_count == 0 || vertex_count > 65535)
    throw Error(fmt::format("bake-visibility: {} rows in one dispatch; expected 1 to 65535 (one work group per row)",
                            vertex_count));
  gpu::BakeVisibilityParams p{};
  p.vertex_count = vertex_count;
  p.map_resolution = r;
  p.resolution = rv;
  // The host's float (BoundarySsdf, ssdf_from_map), computed here once.
  p.half_texel_spacing = 0.5f * std::sqrt(2.0f * float(std::numbers::pi) / float(rv * rv));
  return p;
}

BufferHandle add_bake_visibility_pass(Graph& g, BufferHandle maps, const gpu::BakeVisibilityParams& params) {
  const uint64_t map_bytes = uint64_t(params.vertex_count) * params.map_resolution * params.map_resolution * sizeof(float);
  const uint64_t ssdf_bytes = uint64_t(params.vertex_count) * params.resolution * params.resolution * sizeof(float);
  if (maps.valid() && maps.index < g.resources().size() && g.resources()[maps.index].buffer.size_bytes < map_bytes)
    throw Error(fmt::format("bake-visibility: '{}' holds {} bytes, {} rows of {}x{} maps need {}",
                            g.resources()[maps.index].name, g.resources()[maps.index].buffer.size_bytes,
                            params.vertex_count, params.map_resolution, params.map_resolution, map_bytes));
  BufferHandle out;
  g.add_pass("bake-visibility", [&](PassBuilder& b) {
    BufferHandle in = b.read(maps);
    out = b.write(b.create("visibility-ssdf", BufferDesc{ssdf_bytes, false}));
    return [=, ssdf = out](PassContext& ctx) {
      static const vk::BindingDecl bindings[] = {
          {SGB_BAKE_VISIBILITY_BINDING_MAPS, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_BAKE_VISIBILITY_BINDING_SSDF, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
      };
      // Up to 32 x 32 texels, 4 per invocation; above, 16 (shared/bake_visibility.h).
      const bool small = params.resolution * params.resolution <= SGB_BAKE_VISIBILITY_GROUP * SGB_BAKE_VISIBILITY_SMALL_QUERIES;
      vk::ComputePipeline& pipeline =
          ctx.pipeline(small ? "bake_visibility_small" : "bake_visibility", bindings, sizeof(gpu::BakeVisibilityParams));
      ctx.bind(pipeline, vk::DescriptorWriter()
                             .storage_buffer(SGB_BAKE_VISIBILITY_BINDING_MAPS, ctx.buffer(in))
                             .storage_buffer(SGB_BAKE_VISIBILITY_BINDING_SSDF, ctx.buffer(ssdf)));
      ctx.push_constants(pipeline, params);
      ctx.dispatch(params.vertex_count);
    };
  });
  return out;
}

DeviceVisibilityBaker::DeviceVisibilityBaker(vk::Context& context)
    : context_(context), allocator_(context), pipelines_(context), executor_(context, allocator_, pipelines_) {}

DeviceVisibilityBaker::~DeviceVisibilityBaker() = default;

DeviceVisibilityBaker::Result DeviceVisibilityBaker::run(std::span<const float> maps, uint32_t vertices, uint32_t r,
                                                         uint32_t rv, std::span<float> out, uint64_t max_batch_bytes) {
  bake_visibility_params(1, r, rv);  // checks R and R_v before anything is sized
  const uint64_t texels = uint64_t(r) * r, vtexels = uint64_t(rv) * rv;
  if (maps.size() != texels * vertices || out.size() != vtexels * vertices)
    throw Error(fmt::format("bake-visibility: {} rows need {} map values ({}x{} each) and {} outputs ({}x{} each), "
                            "got {} and {}",
                            vertices, texels * vertices, r, r, vtexels * vertices, rv, rv, maps.size(), out.size()));
  const uint64_t row_bytes = texels * sizeof(float);
  if (row_bytes > max_batch_bytes)
    throw Error(fmt::format("bake-visibility: one {}x{} map is {} bytes, more than the batch budget of {} bytes; "
                            "raise the budget",
                            r, r, row_bytes, max_batch_bytes));
  Result result;
  if (vertices == 0) return result;
  // Rows per batch: the byte budget, the storage-buffer range, and 65535 groups.
  const uint64_t range = context_.properties().limits.maxStorageBufferRange;
  const uint32_t batch =
      uint32_t(std::min<uint64_t>({max_batch_bytes / row_bytes, range / row_bytes, 65535u, uint64_t(vertices)}));
  // One staging buffer for every batch: each execute() waits for the device, so the host may
  // overwrite it before the next graph imports it again as host-written.
  vk::Buffer staging(context_, allocator_, batch * row_bytes, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, vk::MemoryUsage::Upload,
                     "visibility-maps-staging");
  ImportedPhysical physical{&staging, nullptr, Access::HostWrite};
  for (uint32_t done = 0; done < vertices; done += batch) {
    const uint32_t n = std::min(batch, vertices - done);
    std::memcpy(staging.mapped(), maps.data() + done * texels, n * row_bytes);
    physical.last_access = Access::HostWrite;
    Graph g;
    const BufferHandle src = g.import("visibility-maps-staging", BufferDesc{n * row_bytes, true}, &physical, Access::HostWrite);
    const BufferHandle device_maps = passes::add_upload_pass(g, "upload-visibility-maps", src, "visibility-maps");
    const BufferHandle ssdf = add_bake_visibility_pass(g, device_maps, bake_visibility_params(n, r, rv));
    const BufferHandle readback = passes::add_buffer_readback_pass(g, "readback-visibility", ssdf);
    const ExecutionReport report = executor_.execute(g);
    for (const PassTiming& t : report.passes)
      if (t.name == "bake-visibility") result.gpu_ms += t.gpu_ms;
    std::memcpy(out.data() + done * vtexels, executor_.mapped(g, readback), n * vtexels * sizeof(float));
    ++result.batches;
  }
  return result;
}

}  // namespace sgb::bake
