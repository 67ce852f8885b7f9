#include "bake/device_bake.h"

#include <fmt/format.h>

#include <algorithm>
#include <cstring>

#include "bake/device_visibility.h"
#include "bake/visibility.h"
#include "core/error.h"
#include "passes/copy_passes.h"
#include "shared/hemisphere.h"

namespace sgb::bake {

using namespace graph;

BvhBuildOptions bake_bvh_options() {
  BvhBuildOptions o;
  o.triangle_pairs = true;
  o.max_leaf_size = 2;
  return o;
}

glm::uvec2 bake_mask_tiles(uint32_t r) {
  return {SGB_BAKE_MASK_TILES_X(r), SGB_BAKE_MASK_TILES_Y(r)};
}

std::vector<gpu::BakeTileCone> bake_tile_cones(uint32_t r) {
  const glm::uvec2 side = bake_mask_tiles(r);
  std::vector<gpu::BakeTileCone> cones(size_t(side.x) * side.y);
  std::vector<glm::dvec3> dirs;
  for (uint32_t ty = 0; ty < side.y; ++ty)
    for (uint32_t tx = 0; tx < side.x; ++tx) {
      dirs.clear();
      glm::dvec3 sum(0.0);
      for (uint32_t j = ty * SGB_BAKE_MASK_TILE_H; j < std::min(r, (ty + 1) * SGB_BAKE_MASK_TILE_H); ++j)
        for (uint32_t i = tx * SGB_BAKE_MASK_TILE_W; i < std::min(r, (tx + 1) * SGB_BAKE_MASK_TILE_W); ++i) {
          const glm::vec2 s((float(i) + 0.5f) / float(r), (float(j) + 0.5f) / float(r));
          dirs.push_back(glm::normalize(glm::dvec3(gpu::sgb_hemisphere_direction(s))));
          sum += dirs.back();
        }
      const glm::dvec3 axis = glm::normalize(sum);
      double cos_max = 1.0;
      for (const glm::dvec3& d : dirs) cos_max = std::min(cos_max, glm::dot(d, axis));
      const double half = std::acos(std::clamp(cos_max, -1.0, 1.0)) + 1e-3;
      cones[size_t(ty) * side.x + tx].axis_cos = glm::vec4(glm::vec3(axis), float(std::cos(std::min(half, 3.14159))));
    }
  return cones;
}

BakeMapsTableBuffers::BakeMapsTableBuffers(GraphExecutor& executor, const Bvh& bvh, std::span<const glm::vec3> origins,
                                           uint32_t resolution)
    : resolution_(resolution) {
  const std::vector<gpu::BvhChild> paths = bvh_origin_path_texels(bvh, origins);
  paths_ = passes::PersistentBuffer::upload(executor, "bake-origin-paths", paths.data(), paths.size() * sizeof(paths[0]),
                                            VK_FORMAT_R32G32B32A32_UINT);
  set_resolution(executor, resolution);
  triangle_pairs_ = bvh.triangle_pairs;
  const std::vector<gpu::BvhTriangle> rotated = bvh.triangle_pairs ? bvh_rotated_triangle_pairs(bvh) : bvh_rotated_triangles(bvh);
  rotated_triangles_ = passes::PersistentBuffer::upload(executor, "bake-rotated-triangles", rotated.data(),
                                                        rotated.size() * sizeof(rotated[0]), VK_FORMAT_R32G32B32A32_SFLOAT);
}

void BakeMapsTableBuffers::set_resolution(GraphExecutor& executor, uint32_t resolution) {
  const std::vector<gpu::BakeTileCone> cones = bake_tile_cones(resolution);
  cones_ = passes::PersistentBuffer::upload(executor, "bake-tile-cones", cones.data(), cones.size() * sizeof(cones[0]),
                                            VK_FORMAT_R32G32B32A32_SFLOAT);
  resolution_ = resolution;
}

BakeMapsTables BakeMapsTableBuffers::import(Graph& graph) const {
  return {paths_->import(graph),  paths_->texel_view(),  cones_->import(graph),
          cones_->texel_view(),   rotated_triangles_->import(graph), rotated_triangles_->texel_view(),
          triangle_pairs_};
}

BakeMapsOutput add_bake_maps_pass(Graph& g, const passes::SceneBuffers& scene, const BakeMapsTables& tables,
                                  const gpu::BakeMapsParams& params) {
  const passes::BvhBuffers& bvh = scene.bvh;
  const uint64_t texels = uint64_t(params.vertex_count) * params.resolution * params.resolution;
  const glm::uvec2 mask_side = bake_mask_tiles(params.resolution);
  const uint32_t mask_tiles = mask_side.x * mask_side.y;
  BufferHandle masks;
  g.add_pass("bake-tile-masks", [&](PassBuilder& b) {
    b.read(bvh.nodes, Access::SampledRead);
    b.read(scene.vertices, Access::SampledRead);
    b.read(tables.paths, Access::SampledRead);
    b.read(tables.cones, Access::SampledRead);
    masks = b.write(b.create("bake-tile-masks", BufferDesc{uint64_t(mask_tiles) * params.vertex_count * 8, false}));
    return [=, m = masks, node_view = bvh.node_texels, vertex_view = scene.vertex_texels](PassContext& ctx) {
      static const vk::BindingDecl mask_bindings[] = {
          {SGB_BAKE_TILE_MASKS_BINDING_NODES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_BAKE_TILE_MASKS_BINDING_VERTICES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_BAKE_TILE_MASKS_BINDING_PATHS, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_BAKE_TILE_MASKS_BINDING_CONES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_BAKE_TILE_MASKS_BINDING_MASKS, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
      };
      vk::ComputePipeline& pipeline = ctx.pipeline("bake_tile_masks", mask_bindings, sizeof(gpu::BakeMapsParams));
      ctx.bind(pipeline, vk::DescriptorWriter()
                             .uniform_texel_buffer(SGB_BAKE_TILE_MASKS_BINDING_NODES, node_view)
                             .uniform_texel_buffer(SGB_BAKE_TILE_MASKS_BINDING_VERTICES, vertex_view)
                             .uniform_texel_buffer(SGB_BAKE_TILE_MASKS_BINDING_PATHS, tables.path_texels)
                             .uniform_texel_buffer(SGB_BAKE_TILE_MASKS_BINDING_CONES, tables.cone_texels)
                             .storage_buffer(SGB_BAKE_TILE_MASKS_BINDING_MASKS, ctx.buffer(m)));
      ctx.push_constants(pipeline, params);
      ctx.dispatch((mask_tiles + SGB_BAKE_TILE_MASKS_GROUP - 1) / SGB_BAKE_TILE_MASKS_GROUP, params.vertex_count);
    };
  });
  static const vk::BindingDecl bindings[] = {
      {SGB_BAKE_MAPS_BINDING_NODES, VK_DESCRIPTOR_TYPE_STORAGE_TEXEL_BUFFER},
      {SGB_BAKE_MAPS_BINDING_TRIANGLES, VK_DESCRIPTOR_TYPE_STORAGE_TEXEL_BUFFER},
      {SGB_BAKE_MAPS_BINDING_VERTICES, VK_DESCRIPTOR_TYPE_STORAGE_TEXEL_BUFFER},
      {SGB_BAKE_MAPS_BINDING_MAPS, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
      {SGB_BAKE_MAPS_BINDING_PATHS, VK_DESCRIPTOR_TYPE_STORAGE_TEXEL_BUFFER},
      {SGB_BAKE_MAPS_BINDING_RETRACE, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
      {SGB_BAKE_MAPS_BINDING_MASKS, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
  };
  // The retrace list has room for every texel, so no ray is ever left without a result.
  BufferHandle list;
  g.add_pass("bake-maps-retrace-reset", [&](PassBuilder& b) {
    list = b.write(b.create("bake-retrace-list", BufferDesc{SGB_BAKE_MAPS_RETRACE_HEADER_BYTES + texels * 4, false}),
                   Access::TransferWrite);
    return [=, l = list](PassContext& ctx) { vkCmdFillBuffer(ctx.cmd(), ctx.buffer(l), 0, SGB_BAKE_MAPS_RETRACE_HEADER_BYTES, 0u); };
  });
  BufferHandle maps;
  const auto pass = [&](const char* name, bool retrace) {
    g.add_pass(name, [&](PassBuilder& b) {
      b.read(bvh.nodes);  // storage texel buffers, as the other tables
      b.read(tables.rotated_triangles);
      b.read(scene.vertices);
      b.read(tables.paths);
      b.read(masks);
      maps = retrace ? b.write(maps, Access::StorageReadWrite) : b.write(b.create("distance-maps", BufferDesc{texels * 4, false}));
      list = b.write(list, Access::StorageReadWrite);
      return [=, m = maps, l = list, tm = masks, node_view = bvh.node_texels, triangle_view = tables.rotated_triangle_texels,
              vertex_view = scene.vertex_texels, path_view = tables.path_texels](PassContext& ctx) {
        const uint32_t spec[] = {retrace ? 1u : 0u, tables.triangle_pairs ? 1u : 0u};
        vk::ComputePipeline& pipeline = ctx.pipeline("bake_maps", bindings, sizeof(gpu::BakeMapsParams), spec);
        ctx.bind(pipeline, vk::DescriptorWriter()
                               .storage_texel_buffer(SGB_BAKE_MAPS_BINDING_NODES, node_view)
                               .storage_texel_buffer(SGB_BAKE_MAPS_BINDING_TRIANGLES, triangle_view)
                               .storage_texel_buffer(SGB_BAKE_MAPS_BINDING_VERTICES, vertex_view)
                               .storage_buffer(SGB_BAKE_MAPS_BINDING_MAPS, ctx.buffer(m))
                               .storage_texel_buffer(SGB_BAKE_MAPS_BINDING_PATHS, path_view)
                               .storage_buffer(SGB_BAKE_MAPS_BINDING_RETRACE, ctx.buffer(l))
                               .storage_buffer(SGB_BAKE_MAPS_BINDING_MASKS, ctx.buffer(tm)));
        ctx.push_constants(pipeline, params);
        if (retrace)  // a grid-stride loop over the list, whose length only the device knows
          ctx.dispatch(uint32_t(std::min<uint64_t>((texels + SGB_BAKE_MAPS_GROUP - 1) / SGB_BAKE_MAPS_GROUP,
                                                   SGB_BAKE_MAPS_RETRACE_GROUPS)));
        else
          ctx.dispatch(params.tiles_per_side * params.tiles_per_side, params.vertex_count);
      };
    });
  };
  pass("bake-maps", false);
  pass("bake-maps-retrace", true);
  return {maps, list, masks};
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
  const glm::uvec2 mask_tiles = bake_mask_tiles(r);
  const uint64_t batch_row_bytes = 2 * row_bytes + uint64_t(mask_tiles.x) * mask_tiles.y * sizeof(glm::uvec2);
  if (batch_row_bytes > max_batch_bytes)
    throw Error(fmt::format("bake: one {}x{} map, its retrace list and its tile masks take {} bytes, more than the batch "
                            "budget of {} bytes; raise the budget or lower the resolution",
                            r, r, batch_row_bytes, max_batch_bytes));
  const uint64_t vtexels = uint64_t(visibility_resolution) * visibility_resolution;
  if (visibility_resolution > 0) {
    check_visibility_resolution(r, visibility_resolution);
    if (visibility_out.size() != vtexels * count)
      throw Error(fmt::format("bake: visibility output holds {} floats, expected {} ({} vertices x {} texels)",
                              visibility_out.size(), vtexels * count, count, vtexels));
  }
  // Rows per batch: the byte budget (the maps and the retrace list, 4 bytes per texel each, and
  // the tile masks), the storage-buffer range, and 65535 groups in y.
  const uint64_t range = context_.properties().limits.maxStorageBufferRange - SGB_BAKE_MAPS_RETRACE_HEADER_BYTES;
  const uint32_t batch =
      uint32_t(std::min<uint64_t>({max_batch_bytes / batch_row_bytes, range / row_bytes, 65535u, uint64_t(count)}));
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
    origins_ = std::move(moved.positions);
    tables_.reset();
    origins_offset_ = offset;
  }
  if (!tables_)
    tables_ = std::make_unique<BakeMapsTableBuffers>(executor_, bvh_, origins_, r);
  else if (tables_->resolution() != r)
    tables_->set_resolution(executor_, r);
  for (uint32_t done = 0; done < count; done += batch) {
    params.first_vertex = first + done;
    params.vertex_count = std::min(batch, count - done);
    Graph g;
    const passes::SceneBuffers buffers = origins_scene_->import(g);
    const BakeMapsOutput baked = add_bake_maps_pass(g, buffers, tables_->import(g), params);
    const BufferHandle maps = baked.maps;
    BufferHandle readback = passes::add_buffer_readback_pass(g, "readback-maps", maps);
    BufferHandle retrace_readback = passes::add_buffer_readback_pass(g, "readback-retrace-count", baked.retrace_list, 4);
    BufferHandle vis_readback;
    if (visibility_resolution > 0) {
      const BufferHandle ssdf = add_bake_visibility_pass(
          g, maps, bake_visibility_params(params.vertex_count, r, visibility_resolution));
      vis_readback = passes::add_buffer_readback_pass(g, "readback-visibility", ssdf);
    }
    const ExecutionReport report = executor_.execute(g);
    for (const PassTiming& t : report.passes) {
      if (t.name == "bake-tile-masks" || t.name == "bake-maps" || t.name == "bake-maps-retrace") result.gpu_ms += t.gpu_ms;
      if (t.name == "bake-maps-retrace") result.retrace_gpu_ms += t.gpu_ms;
      if (t.name == "bake-visibility") result.visibility_gpu_ms += t.gpu_ms;
    }
    std::memcpy(out.data() + uint64_t(done) * r * r, executor_.mapped(g, readback), params.vertex_count * row_bytes);
    uint32_t retraced = 0;
    std::memcpy(&retraced, executor_.mapped(g, retrace_readback), sizeof(retraced));
    result.retraced_rays += retraced;
    if (visibility_resolution > 0)
      std::memcpy(visibility_out.data() + uint64_t(done) * vtexels, executor_.mapped(g, vis_readback),
                  params.vertex_count * vtexels * sizeof(float));
    ++result.batches;
  }
  result.rays = uint64_t(count) * r * r;
  return result;
}

}  // namespace sgb::bake
