#include "frame/ray_caster.h"

#include <cstring>

#include "passes/copy_passes.h"

namespace sgb {

using namespace graph;

RayCaster::RayCaster(vk::Context& context, const Bvh& bvh)
    : context_(context),
      allocator_(context),
      pipelines_(context),
      executor_(context, allocator_, pipelines_),
      bvh_(executor_, bvh) {}

RayCaster::~RayCaster() = default;

RayCaster::Result RayCaster::trace(std::span<const gpu::Ray> rays, passes::RayQuery query, uint32_t ignore_triangle) {
  Result result;
  if (rays.empty()) return result;
  const uint64_t bytes = rays.size_bytes();
  vk::Buffer staging(context_, allocator_, bytes, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, vk::MemoryUsage::Upload, "rays-staging");
  std::memcpy(staging.mapped(), rays.data(), bytes);
  ImportedPhysical staging_physical{&staging, nullptr, Access::HostWrite};

  Graph g;
  BufferHandle src = g.import("rays-staging", BufferDesc{bytes, true}, &staging_physical, Access::HostWrite);
  BufferHandle ray_buffer = passes::add_upload_pass(g, "upload-rays", src, "rays");
  BufferHandle hits = passes::add_ray_cast_pass(g, bvh_.import(g), ray_buffer,
                                                {uint32_t(rays.size()), query, ignore_triangle, register_stack_entries,
                                                 descend_to_origin});
  BufferHandle readback = passes::add_buffer_readback_pass(g, "readback-hits", hits);
  ExecutionReport report = executor_.execute(g);
  for (const PassTiming& t : report.passes)
    if (t.name == "ray-cast") result.gpu_ms = t.gpu_ms;
  result.hits.resize(rays.size());
  std::memcpy(result.hits.data(), executor_.mapped(g, readback), rays.size() * sizeof(gpu::RayHit));
  return result;
}

}  // namespace sgb
