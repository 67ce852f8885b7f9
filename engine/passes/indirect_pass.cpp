#include "passes/indirect_pass.h"

#include <fmt/format.h>

#include <algorithm>
#include <vector>

#include "core/error.h"
#include "graph/graph_executor.h"
#include "passes/env_background_pass.h"
#include "passes/screen_tiles.h"
#include "shared/indirect.h"
#include "shared/sg_direct.h"

namespace sgb::passes {

using namespace graph;

IndirectOutputs add_indirect_gather_pass(Graph& g, const IndirectInputs& in, const IndirectParams& p) {
  if (in.maps.terms == 0 || in.maps.terms > kMaxDistanceTerms)
    throw InputError(fmt::format("the bake has {} distance PCA terms; the indirect pass reads 1 to {}: rebake with "
                                 "--terms {} or fewer",
                                 in.maps.terms, kMaxDistanceTerms, kMaxDistanceTerms));
  if (p.samples == 0) throw InputError("the indirect pass needs at least one sample per pixel (--samples)");
  gpu::IndirectParams push{};
  const uint32_t screen_height = p.screen_height ? p.screen_height : p.height;
  push.camera = camera_ray_basis(p.camera, p.width, screen_height, p.pixel_offset);
  push.width = p.width;
  push.height = p.height;
  push.screen_height = screen_height;
  const std::string& sfx = p.name_suffix;
  push.samples = p.samples;
  push.resolution = in.maps.resolution;
  push.distance_scale = in.maps.distance_scale;
  push.miss_below = in.maps.miss_below;
  push.seed = p.seed;
  push.depth_tolerance = p.depth_tolerance;
  // The deferred fallback (shared/indirect.h) where its queue and slots fit one storage binding.
  const uint64_t slot_count = uint64_t(p.width) * p.height * p.samples;
  const uint64_t queue_bytes = (slot_count + SGB_INDIRECT_QUEUE_HEADER_UVEC4) * 16, slot_bytes = slot_count * 16;
  const bool deferred = p.fallback && !p.trace_all && p.deferred_fallback && p.samples <= SGB_INDIRECT_MAX_DEFERRED_SAMPLES &&
                        uint64_t(p.width) * p.height < (1ull << 27) && queue_bytes <= kMaxDeferredBytes;
  // The variant is compiled in (specialization constants), not branched on.
  const uint32_t flags = (deferred ? SGB_INDIRECT_FLAG_DEFERRED : 0u) | (p.fallback ? SGB_INDIRECT_FLAG_FALLBACK : 0u) | (p.trace_all ? SGB_INDIRECT_FLAG_TRACE_ALL : 0u) |
                         (p.exact ? SGB_INDIRECT_FLAG_EXACT : 0u) | (p.specular_sampling ? 0u : SGB_INDIRECT_FLAG_COSINE_ONLY) |
                         (p.glossy_materials ? SGB_INDIRECT_FLAG_GLOSSY : 0u) | (p.uniform ? SGB_INDIRECT_FLAG_UNIFORM : 0u) |
                         (!deferred && !p.write_indirect ? SGB_INDIRECT_FLAG_COMBINED_ONLY : 0u);
  const vk::Specialization spec{(in.maps.terms + 7) / 8, flags};
  const vk::Specialization background_spec{(in.maps.terms + 7) / 8, flags | SGB_INDIRECT_FLAG_BACKGROUND};
  static_assert(SGB_INDIRECT_GROUP_X == kScreenTile && SGB_INDIRECT_GROUP_Y == kScreenTile);
  const std::vector<TileDispatch> dispatches =
      screen_tile_dispatches(p.geometry_tiles, p.width, p.height);
  push.env_intensity = p.env_intensity;
  const gpu::EnvironmentLookup rotation = environment_lookup(1, 1, p.env_rotation_deg, p.env_intensity);
  push.rotation_cos = rotation.rotation_cos;
  push.rotation_sin = rotation.rotation_sin;
  push.lobe_count = p.lobe_count;
  IndirectOutputs out;
  BufferHandle queue;
  if (deferred)
    g.add_pass("indirect-queue-reset" + sfx, [&](PassBuilder& b) {
      queue = b.write(b.create("indirect-fallback-queue" + sfx, BufferDesc{queue_bytes, false}), Access::TransferWrite);
      return [=, q = queue](PassContext& ctx) { vkCmdFillBuffer(ctx.cmd(), ctx.buffer(q), 0, 16, 0u); };
    });
  ImageHandle partial, mask;  // deferred: the gather's screen part and its queued samples
  g.add_pass("indirect-gather" + sfx, [&](PassBuilder& b) {
    b.read(in.scene.vertices, Access::SampledRead);
    b.read(in.scene.triangles, Access::SampledRead);
    b.read(in.scene.materials, Access::SampledRead);
    BufferHandle lobes = b.read(in.lobes, Access::UniformRead);
    b.read(in.table, Access::SampledRead);
    ImageHandle spec_lobe = b.read(in.spec_lobe), spec_color = b.read(in.spec_color);
    b.read(in.maps.rows, Access::SampledRead);
    b.read(in.maps.coefficients, Access::SampledRead);
    ImageHandle position = b.read(in.position), normal = b.read(in.normal), geometric = b.read(in.geometric),
                bary = b.read(in.barycentrics), lookup = b.read(in.lookup), direct = b.read(in.direct);
    const ImageHandle screen_geometric = in.screen_geometric.valid() ? b.read(in.screen_geometric) : geometric;
    const ImageHandle screen_bary = in.screen_barycentrics.valid() ? b.read(in.screen_barycentrics) : bary;
    BufferHandle irradiance = b.read(in.irradiance);
    b.read(in.scene.bvh.nodes, Access::SampledRead);
    b.read(in.scene.bvh.triangles, Access::SampledRead);
    const ImageDesc desc{p.width, p.height, ImageFormat::RGBA32F};
    if (deferred) {
      queue = b.write(queue, Access::StorageReadWrite);
      mask = b.write(b.create("indirect-fallback-mask" + sfx, ImageDesc{p.width, p.height, ImageFormat::R32UI}));
      partial = b.write(b.create("indirect-partial" + sfx, desc));
    } else {  // the shader declares them in every variant: small stand-ins that nothing reads
      queue = b.write(b.create("indirect-fallback-queue" + sfx, BufferDesc{32, false}), Access::StorageReadWrite);
      mask = b.write(b.create("indirect-fallback-mask" + sfx, ImageDesc{1, 1, ImageFormat::R32UI}));
    }
    const ImageHandle indirect_image = deferred          ? partial
                                       : p.write_indirect ? b.write(b.create("indirect-radiance" + sfx, desc))
                                                          : b.write(b.create("indirect-radiance" + sfx, ImageDesc{1, 1, ImageFormat::RGBA32F}));
    // Deferred, the gather writes no combined image (indirect-resolve does): the binding gets the
    // partial image's view, which the compiled shader never stores to through it.
    const ImageHandle combined_image = deferred ? partial : b.write(b.create("combined-radiance" + sfx, desc));
    if (!deferred) {
      if (p.write_indirect) out.indirect = indirect_image;  // else a 1x1 stand-in the shader never stores to
      out.combined = combined_image;
    }
    return [=, q = queue, m = mask, indirect_image = indirect_image, combined_image = combined_image, nodes = in.scene.bvh.node_texels, tris = in.scene.bvh.triangle_texels,
                scene = in.scene, table = in.table_texels, rows = in.maps.row_texels, coeffs = in.maps.coefficient_texels](PassContext& ctx) {
      static const vk::BindingDecl bindings[] = {
          {SGB_INDIRECT_BINDING_VERTICES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_INDIRECT_BINDING_TRIANGLES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_INDIRECT_BINDING_MATERIALS, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_INDIRECT_BINDING_ROWS, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_INDIRECT_BINDING_COEFFS, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_INDIRECT_BINDING_POSITION, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_INDIRECT_BINDING_NORMAL, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_INDIRECT_BINDING_GEOMETRIC, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_INDIRECT_BINDING_BARY, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_INDIRECT_BINDING_LOOKUP, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_INDIRECT_BINDING_DIRECT, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_INDIRECT_BINDING_INDIRECT, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_INDIRECT_BINDING_COMBINED, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_INDIRECT_BINDING_IRRADIANCE, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_INDIRECT_BINDING_NODES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_INDIRECT_BINDING_BVH_TRIS, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_INDIRECT_BINDING_LOBES, VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER},
          {SGB_INDIRECT_BINDING_TABLE, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_INDIRECT_BINDING_SPEC_LOBE, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_INDIRECT_BINDING_SPEC_COLOR, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_INDIRECT_BINDING_QUEUE, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_INDIRECT_BINDING_MASK, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_INDIRECT_BINDING_SCREEN_GEOMETRIC, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_INDIRECT_BINDING_SCREEN_BARY, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
      };
      const auto descriptors = [&] {
        return vk::DescriptorWriter()
                             .storage_buffer(SGB_INDIRECT_BINDING_QUEUE, ctx.buffer(q))
                             .storage_image(SGB_INDIRECT_BINDING_MASK, ctx.view(m))
                             .uniform_texel_buffer(SGB_INDIRECT_BINDING_VERTICES, scene.vertex_texels)
                             .uniform_texel_buffer(SGB_INDIRECT_BINDING_TRIANGLES, scene.triangle_texels)
                             .uniform_texel_buffer(SGB_INDIRECT_BINDING_MATERIALS, scene.material_texels)
                             .uniform_texel_buffer(SGB_INDIRECT_BINDING_ROWS, rows)
                             .uniform_texel_buffer(SGB_INDIRECT_BINDING_COEFFS, coeffs)
                             .storage_image(SGB_INDIRECT_BINDING_POSITION, ctx.view(position))
                             .storage_image(SGB_INDIRECT_BINDING_NORMAL, ctx.view(normal))
                             .storage_image(SGB_INDIRECT_BINDING_GEOMETRIC, ctx.view(geometric))
                             .storage_image(SGB_INDIRECT_BINDING_BARY, ctx.view(bary))
                             .storage_image(SGB_INDIRECT_BINDING_LOOKUP, ctx.view(lookup))
                             .storage_image(SGB_INDIRECT_BINDING_DIRECT, ctx.view(direct))
                             .storage_image(SGB_INDIRECT_BINDING_INDIRECT, ctx.view(indirect_image))
                             .storage_image(SGB_INDIRECT_BINDING_COMBINED, ctx.view(combined_image))
                             .storage_buffer(SGB_INDIRECT_BINDING_IRRADIANCE, ctx.buffer(irradiance))
                             .uniform_texel_buffer(SGB_INDIRECT_BINDING_NODES, nodes)
                             .uniform_texel_buffer(SGB_INDIRECT_BINDING_BVH_TRIS, tris)
                             .uniform_buffer(SGB_INDIRECT_BINDING_LOBES, ctx.buffer(lobes))
                             .uniform_texel_buffer(SGB_INDIRECT_BINDING_TABLE, table)
                             .storage_image(SGB_INDIRECT_BINDING_SPEC_LOBE, ctx.view(spec_lobe))
                             .storage_image(SGB_INDIRECT_BINDING_SPEC_COLOR, ctx.view(spec_color))
                             .storage_image(SGB_INDIRECT_BINDING_SCREEN_GEOMETRIC, ctx.view(screen_geometric))
                             .storage_image(SGB_INDIRECT_BINDING_SCREEN_BARY, ctx.view(screen_bary));
      };
      // The gather on the geometry's tiles, the background variant on the others.
      dispatch_screen_tiles(ctx, dispatches, push, descriptors, [&](bool background) -> vk::ComputePipeline& {
        return ctx.pipeline("indirect_gather", bindings, sizeof(gpu::IndirectParams), background ? background_spec : spec);
      });
    };
  });
  if (!deferred) return out;

  // indirect-fallback: the queue traced with every lane busy, each result into its own slot.
  BufferHandle slots;
  g.add_pass("indirect-fallback" + sfx, [&](PassBuilder& b) {
    BufferHandle qr = b.read(queue);
    ImageHandle position = b.read(in.position), geometric = b.read(in.geometric);
    b.read(in.scene.vertices, Access::SampledRead);
    b.read(in.scene.triangles, Access::SampledRead);
    b.read(in.scene.materials, Access::SampledRead);
    b.read(in.scene.bvh.nodes, Access::SampledRead);
    b.read(in.scene.bvh.triangles, Access::SampledRead);
    b.read(in.table, Access::SampledRead);
    BufferHandle irradiance = b.read(in.irradiance), lobes = b.read(in.lobes, Access::UniformRead);
    slots = b.write(b.create("indirect-fallback-slots" + sfx, BufferDesc{slot_bytes, false}));
    return [=, s = slots, scene = in.scene, table = in.table_texels](PassContext& ctx) {
      static const vk::BindingDecl bindings[] = {
          {SGB_INDIRECT_FALLBACK_BINDING_QUEUE, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_INDIRECT_FALLBACK_BINDING_SLOTS, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_INDIRECT_FALLBACK_BINDING_POSITION, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_INDIRECT_FALLBACK_BINDING_GEOMETRIC, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_INDIRECT_FALLBACK_BINDING_VERTICES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_INDIRECT_FALLBACK_BINDING_TRIANGLES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_INDIRECT_FALLBACK_BINDING_MATERIALS, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_INDIRECT_FALLBACK_BINDING_IRRADIANCE, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_INDIRECT_FALLBACK_BINDING_NODES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_INDIRECT_FALLBACK_BINDING_BVH_TRIS, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_INDIRECT_FALLBACK_BINDING_LOBES, VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER},
          {SGB_INDIRECT_FALLBACK_BINDING_TABLE, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
      };
      vk::ComputePipeline& pipeline = ctx.pipeline("indirect_fallback", bindings, sizeof(gpu::IndirectParams), spec);
      ctx.bind(pipeline, vk::DescriptorWriter()
                             .storage_buffer(SGB_INDIRECT_FALLBACK_BINDING_QUEUE, ctx.buffer(qr))
                             .storage_buffer(SGB_INDIRECT_FALLBACK_BINDING_SLOTS, ctx.buffer(s))
                             .storage_image(SGB_INDIRECT_FALLBACK_BINDING_POSITION, ctx.view(position))
                             .storage_image(SGB_INDIRECT_FALLBACK_BINDING_GEOMETRIC, ctx.view(geometric))
                             .uniform_texel_buffer(SGB_INDIRECT_FALLBACK_BINDING_VERTICES, scene.vertex_texels)
                             .uniform_texel_buffer(SGB_INDIRECT_FALLBACK_BINDING_TRIANGLES, scene.triangle_texels)
                             .uniform_texel_buffer(SGB_INDIRECT_FALLBACK_BINDING_MATERIALS, scene.material_texels)
                             .storage_buffer(SGB_INDIRECT_FALLBACK_BINDING_IRRADIANCE, ctx.buffer(irradiance))
                             .uniform_texel_buffer(SGB_INDIRECT_FALLBACK_BINDING_NODES, scene.bvh.node_texels)
                             .uniform_texel_buffer(SGB_INDIRECT_FALLBACK_BINDING_BVH_TRIS, scene.bvh.triangle_texels)
                             .uniform_buffer(SGB_INDIRECT_FALLBACK_BINDING_LOBES, ctx.buffer(lobes))
                             .uniform_texel_buffer(SGB_INDIRECT_FALLBACK_BINDING_TABLE, table));
      ctx.push_constants(pipeline, push);
      // A grid-stride loop: enough groups to keep every thread busy, each walking the queue.
      const uint64_t groups = std::min<uint64_t>((slot_count + SGB_INDIRECT_FALLBACK_GROUP - 1) / SGB_INDIRECT_FALLBACK_GROUP, 1024);
      ctx.dispatch(uint32_t(groups));
    };
  });

  // indirect-resolve: the screen part plus the slots, in k order.
  g.add_pass("indirect-resolve" + sfx, [&](PassBuilder& b) {
    ImageHandle part = b.read(partial), mk = b.read(mask), direct = b.read(in.direct);
    BufferHandle s = b.read(slots);
    const ImageDesc desc{p.width, p.height, ImageFormat::RGBA32F};
    out.indirect = b.write(b.create("indirect-radiance" + sfx, desc));
    out.combined = b.write(b.create("combined-radiance" + sfx, desc));
    return [=, o = out](PassContext& ctx) {
      static const vk::BindingDecl bindings[] = {
          {SGB_INDIRECT_RESOLVE_BINDING_PARTIAL, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_INDIRECT_RESOLVE_BINDING_MASK, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_INDIRECT_RESOLVE_BINDING_SLOTS, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_INDIRECT_RESOLVE_BINDING_DIRECT, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_INDIRECT_RESOLVE_BINDING_INDIRECT, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_INDIRECT_RESOLVE_BINDING_COMBINED, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
      };
      vk::ComputePipeline& pipeline = ctx.pipeline("indirect_resolve", bindings, sizeof(gpu::IndirectParams));
      ctx.bind(pipeline, vk::DescriptorWriter()
                             .storage_image(SGB_INDIRECT_RESOLVE_BINDING_PARTIAL, ctx.view(part))
                             .storage_image(SGB_INDIRECT_RESOLVE_BINDING_MASK, ctx.view(mk))
                             .storage_buffer(SGB_INDIRECT_RESOLVE_BINDING_SLOTS, ctx.buffer(s))
                             .storage_image(SGB_INDIRECT_RESOLVE_BINDING_DIRECT, ctx.view(direct))
                             .storage_image(SGB_INDIRECT_RESOLVE_BINDING_INDIRECT, ctx.view(o.indirect))
                             .storage_image(SGB_INDIRECT_RESOLVE_BINDING_COMBINED, ctx.view(o.combined)));
      ctx.push_constants(pipeline, push);
      ctx.dispatch((push.width + SGB_INDIRECT_GROUP_X - 1) / SGB_INDIRECT_GROUP_X,
                   (push.height + SGB_INDIRECT_GROUP_Y - 1) / SGB_INDIRECT_GROUP_Y);
    };
  });
  return out;
}

}  // namespace sgb::passes
