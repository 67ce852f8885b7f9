#include "bake/device_bake.h"

#include <fmt/format.h>

#include <algorithm>
#include <cstring>

#include "bake/device_visibility.h"
#include "bake/visibility.h"
#include "core/error.h"
#include "passes/copy_passes.h"

namespace sgb::bake {

using namespace graph;

BufferHandle add_bake_maps_pass(Graph& g, const passes::BvhBuffers& bvh, BufferHandle vertices,
                                const gpu::BakeMapsParams& params) {
  const uint64_t bytes = uint64_t(params.vertex_count) * params.resolution * params.resolution * sizeof(float);
  BufferHandle out;
  g.add_pass("bake-maps", [&](PassBuilder& b) {
    b.read(bvh.nodes, Access::SampledRead);
    b.read(bvh.triangles, Access::SampledRead);
    BufferHandle in = b.read(vertices);
    out = b.write(b.create("distance-maps", BufferDesc{bytes, false}));
    return [=, maps = out, node_view = bvh.node_texels, triangle_view = bvh.triangle_texels](PassContext& ctx) {
      static const vk::BindingDecl bindings[] = {
          {SGB_BAKE_MAPS_BINDING_NODES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_BAKE_MAPS_BINDING_TRIANGLES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_BAKE_MAPS_BINDING_VERTICES, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_BAKE_MAPS_BINDING_MAPS, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
      };
      vk::ComputePipeline& pipeline = ctx.pipeline("bake_maps", bindings, sizeof(gpu::BakeMapsParams));
      ctx.bind(pipeline, vk::DescriptorWriter()
                             .uniform_texel_buffer(SGB_BAKE_MAPS_BINDING_NODES, node_view)
                             .uniform_texel_buffer(SGB_BAKE_MAPS_BINDING_TRIANGLES, triangle_view)
                             .storage_buffer(SGB_BAKE_MAPS_BINDING_VERTICES, ctx.buffer(in))
                             .storage_buffer(SGB_BAKE_MAPS_BINDING_MAPS, ctx.buffer(maps)));
      ctx.push_constants(pipeline, params);
      ctx.dispatch(params.tiles_per_side * params.tiles_per_side, params.vertex_count);
    };
  });
  return out;
}

DeviceMapBaker::DeviceMapBaker(vk::Context& context, const Scene& scene, const Bvh& bvh)
    : scene_(scene),
      context_(context),
      allocator_(context),
      pipelines_(context),
      executor_(context, allocator_, pipelines_),
      bvh_(bvh) {}

DeviceMapBaker::~DeviceMapBaker() = default;

DeviceMapBaker::Result DeviceMapBaker::bake(const MapBakeSettings& st, uint32_t first, uint32_t count,
                                            std::span<float> out, uint64_t max_batch_bytes,
                                            uint32_t visibility_resolution, std::span<float> visibility_out) {
  const uint32_t r = st.resolution;
  const uint64_t row_bytes = uint64_t(r) * r * sizeof(float);
  if (r == 0) throw Error("bake: map resolution 0; expected at least 1");
  if (uint64_t(first) + count > scene_.positions.size())
    throw Error(fmt::format("bake: vertices {}..{} are outside the scene's {} vertices", first,
                            uint64_t(first) + count, scene_.positions.size()));
  if (out.size() != uint64_t(r) * r * count)
    throw Error(fmt::format("bake: output holds {} floats, expected {} ({} vertices x {} texels)", out.size(),
                            uint64_t(r) * r * count, count, uint64_t(r) * r));
  if (row_bytes > max_batch_bytes)
    throw Error(fmt::format("bake: one {}x{} map is {} bytes, more than the batch budget of {} bytes; raise the "
                            "budget or lower the resolution",
                            r, r, row_bytes, max_batch_bytes));
  const uint64_t vtexels = uint64_t(visibility_resolution) * visibility_resolution;
  if (visibility_resolution > 0) {
    check_visibility_resolution(r, visibility_resolution);
    if (visibility_out.size() != vtexels * count)
      throw Error(fmt::format("bake: visibility output holds {} floats, expected {} ({} vertices x {} texels)",
                              visibility_out.size(), vtexels * count, count, vtexels));
  }
  // Rows per batch: the byte budget, the storage-buffer range, and 65535 groups in y.
  const uint64_t range = context_.properties().limits.maxStorageBufferRange;
  const uint32_t batch =
      uint32_t(std::min<uint64_t>({max_batch_bytes / row_bytes, range / row_bytes, 65535u, uint64_t(count)}));
  Result result;
  gpu::BakeMapsParams params{};
  params.resolution = r;
  params.tiles_per_side = (r + SGB_BAKE_MAPS_TILE - 1) / SGB_BAKE_MAPS_TILE;
  params.distance_scale = st.distance_scale > 0.0f ? st.distance_scale : default_distance_scale(scene_);
  const float offset = st.normal_offset > 0.0f ? st.normal_offset : default_normal_offset(scene_);
  // The shader's vertex buffer holds the ray origins themselves.
  if (!origins_scene_ || origins_offset_ != offset) {
    Scene moved = scene_;
    moved.positions = bake_origins(scene_, offset);
    origins_scene_ = std::make_unique<DeviceScene>(executor_, moved, bvh_);
    origins_offset_ = offset;
  }
  for (uint32_t done = 0; done < count; done += batch) {
    params.first_vertex = first + done;
    params.vertex_count = std::min(batch, count - done);
    Graph g;
    const passes::SceneBuffers buffers = origins_scene_->import(g);
    BufferHandle maps = add_bake_maps_pass(g, buffers.bvh, buffers.vertices, params);
    BufferHandle readback = passes::add_buffer_readback_pass(g, "readback-maps", maps);
    BufferHandle vis_readback;
    if (visibility_resolution > 0) {
      const BufferHandle ssdf = add_bake_visibility_pass(
          g, maps, bake_visibility_params(params.vertex_count, r, visibility_resolution));
      vis_readback = passes::add_buffer_readback_pass(g, "readback-visibility", ssdf);
    }
    const ExecutionReport report = executor_.execute(g);
    for (const PassTiming& t : report.passes) {
      if (t.name == "bake-maps") result.gpu_ms += t.gpu_ms;
      if (t.name == "bake-visibility") result.visibility_gpu_ms += t.gpu_ms;
    }
    std::memcpy(out.data() + uint64_t(done) * r * r, executor_.mapped(g, readback), params.vertex_count * row_bytes);
    if (visibility_resolution > 0)
      std::memcpy(visibility_out.data() + uint64_t(done) * vtexels, executor_.mapped(g, vis_readback),
                  params.vertex_count * vtexels * sizeof(float));
    ++result.batches;
  }
  result.rays = uint64_t(count) * r * r;
  return result;
}

}  // namespace sgb::bake
