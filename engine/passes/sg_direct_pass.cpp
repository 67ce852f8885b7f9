#include "passes/sg_direct_pass.h"

#include <fmt/format.h>

#include "core/error.h"
#include "graph/graph_executor.h"
#include "passes/env_background_pass.h"
#include "passes/screen_tiles.h"
#include "shared/sg_direct.h"

namespace sgb::passes {

using namespace graph;

const char* to_string(CosineMode mode) { return mode == CosineMode::Paper ? "paper" : "accurate"; }

VertexVisibilityOutputs add_vertex_visibility_pass(Graph& g, BufferHandle vertices, BufferHandle lobes,
                                                   const VisibilityBuffers& vis, BufferHandle table, BufferHandle irradiance,
                                                   const VertexVisibilityParams& p) {
  if (vis.terms == 0 || vis.terms > kMaxVisibilityTerms)
    throw InputError(fmt::format("the bake's visibility has {} PCA terms; the direct pass reads 1 to {}: rebake with "
                                 "--visibility-terms {} or fewer",
                                 vis.terms, kMaxVisibilityTerms, kMaxVisibilityTerms));
  gpu::VertexVisibilityParams push{};
  push.env = environment_lookup(1, 1, p.env_rotation_deg, 1.0f);
  push.vertex_count = p.vertex_count;
  push.lobe_count = p.lobe_count;
  push.resolution = vis.resolution;
  push.terms = vis.terms;
  push.lobe_axis = p.lobe_axis ? 1u : 0u;
  push.cosine = uint32_t(p.cosine);
  const vk::Specialization spec{(vis.terms + 3) / 4};
  VertexVisibilityOutputs out;
  g.add_pass("vertex-visibility", [&](PassBuilder& b) {
    b.read(vertices, Access::SampledRead);
    b.read(vis.mean, Access::SampledRead);
    b.read(vis.basis, Access::SampledRead);
    b.read(vis.coefficients, Access::SampledRead);
    BufferHandle l = b.read(lobes, Access::UniformRead);
    out.table = b.write(table);
    out.irradiance = b.write(irradiance);
    return [=, t = out.table, e = out.irradiance](PassContext& ctx) {
      static const vk::BindingDecl bindings[] = {
          {SGB_VERTEX_VISIBILITY_BINDING_VERTICES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_VERTEX_VISIBILITY_BINDING_LOBES, VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER},
          {SGB_VERTEX_VISIBILITY_BINDING_VIS_MEAN, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_VERTEX_VISIBILITY_BINDING_VIS_BASIS, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_VERTEX_VISIBILITY_BINDING_VIS_COEFFS, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_VERTEX_VISIBILITY_BINDING_TABLE, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_VERTEX_VISIBILITY_BINDING_IRRADIANCE, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
      };
      vk::ComputePipeline& pipeline = ctx.pipeline("vertex_visibility", bindings, sizeof(gpu::VertexVisibilityParams), spec);
      ctx.bind(pipeline, vk::DescriptorWriter()
                             .uniform_texel_buffer(SGB_VERTEX_VISIBILITY_BINDING_VERTICES, vis.vertex_texels)
                             .uniform_buffer(SGB_VERTEX_VISIBILITY_BINDING_LOBES, ctx.buffer(l))
                             .uniform_texel_buffer(SGB_VERTEX_VISIBILITY_BINDING_VIS_MEAN, vis.mean_texels)
                             .uniform_texel_buffer(SGB_VERTEX_VISIBILITY_BINDING_VIS_BASIS, vis.basis_texels)
                             .uniform_texel_buffer(SGB_VERTEX_VISIBILITY_BINDING_VIS_COEFFS, vis.coefficient_texels)
                             .storage_buffer(SGB_VERTEX_VISIBILITY_BINDING_TABLE, ctx.buffer(t))
                             .storage_buffer(SGB_VERTEX_VISIBILITY_BINDING_IRRADIANCE, ctx.buffer(e)));
      ctx.push_constants(pipeline, push);
      ctx.dispatch((push.vertex_count + SGB_VERTEX_VISIBILITY_GROUP - 1) / SGB_VERTEX_VISIBILITY_GROUP);
    };
  });
  return out;
}

SgDirectOutputs add_sg_direct_pass(Graph& g, const SgDirectInputs& in, const SgDirectParams& p) {
  const bool shadows = p.shadows;
  gpu::SgDirectParams push{};
  push.camera = camera_ray_basis(p.camera, p.width, p.height);
  push.env = environment_lookup(1, 1, p.env_rotation_deg, p.env_intensity);
  push.width = p.width;
  push.height = p.height;
  push.lobe_count = p.lobe_count;
  push.traced_count = p.traced_count;
  push.sharp_end = p.sharp_end;
  if (p.traced_count > 32 || p.traced_count > p.sharp_end || p.sharp_end > p.lobe_count)
    throw Error(fmt::format("sg-direct: lobe ranges traced {} / sharp {} / all {} are out of order", p.traced_count,
                            p.sharp_end, p.lobe_count));
  const bool traced = p.traced_count > 0;
  const vk::Specialization spec{uint32_t(p.cosine) | (shadows ? SGB_SG_DIRECT_FLAG_SHADOWS : 0u) |
                                (p.specular ? SGB_SG_DIRECT_FLAG_SPECULAR : 0u) | (traced ? SGB_SG_DIRECT_FLAG_TRACED : 0u) |
                                (p.lookup ? SGB_SG_DIRECT_FLAG_LOOKUP : 0u) | (p.layers ? SGB_SG_DIRECT_FLAG_LAYERS : 0u)};
  const vk::Specialization background_spec{spec[0] | SGB_SG_DIRECT_FLAG_BACKGROUND};
  static_assert(SGB_SG_DIRECT_GROUP_X == kScreenTile && SGB_SG_DIRECT_GROUP_Y == kScreenTile);
  const std::vector<TileDispatch> dispatches =
      screen_tile_dispatches(p.geometry_tiles, p.width, p.height);

  // sun-shadow: the traced lobes' shadow rays into a bit mask. Without traced lobes (--sun-shadows
  // baked, or no lobe as sharp as a sun) the pass is left out and sg-direct, compiled without the
  // mask's read, gets a 1x1 stand-in.
  ImageHandle sun_mask;
  if (traced) g.add_pass("sun-shadow" + p.name_suffix, [&](PassBuilder& b) {
    BufferHandle lobes = b.read(in.lobes, Access::UniformRead);
    b.read(in.scene.bvh.nodes, Access::SampledRead);
    b.read(in.scene.bvh.triangles, Access::SampledRead);
    ImageHandle position = b.read(in.position), geometric = b.read(in.geometric);
    sun_mask = b.write(b.create("sun-shadow-mask" + p.name_suffix, ImageDesc{p.width, p.height, ImageFormat::R32UI}));
    return [=, mask = sun_mask, nodes = in.scene.bvh.node_texels, tris = in.scene.bvh.triangle_texels](PassContext& ctx) {
      static const vk::BindingDecl bindings[] = {
          {SGB_SUN_SHADOW_BINDING_LOBES, VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER},
          {SGB_SUN_SHADOW_BINDING_POSITION, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_SUN_SHADOW_BINDING_GEOMETRIC, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_SUN_SHADOW_BINDING_NODES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_SUN_SHADOW_BINDING_BVH_TRIS, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_SUN_SHADOW_BINDING_MASK, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
      };
      const auto descriptors = [&] {
        return vk::DescriptorWriter()
            .uniform_buffer(SGB_SUN_SHADOW_BINDING_LOBES, ctx.buffer(lobes))
            .storage_image(SGB_SUN_SHADOW_BINDING_POSITION, ctx.view(position))
            .storage_image(SGB_SUN_SHADOW_BINDING_GEOMETRIC, ctx.view(geometric))
            .uniform_texel_buffer(SGB_SUN_SHADOW_BINDING_NODES, nodes)
            .uniform_texel_buffer(SGB_SUN_SHADOW_BINDING_BVH_TRIS, tris)
            .storage_image(SGB_SUN_SHADOW_BINDING_MASK, ctx.view(mask));
      };
      // The sky's tiles (as sg-direct's) get an empty mask from the background variant.
      dispatch_screen_tiles(ctx, dispatches, push, descriptors, [&](bool background) -> vk::ComputePipeline& {
        return ctx.pipeline("sun_shadow", bindings, sizeof(gpu::SgDirectParams), vk::Specialization{background ? 1u : 0u});
      });
    };
  });

  SgDirectOutputs out;
  g.add_pass("sg-direct" + p.name_suffix, [&](PassBuilder& b) {
    b.read(in.scene.vertices, Access::SampledRead);
    b.read(in.scene.triangles, Access::SampledRead);
    b.read(in.scene.materials, Access::SampledRead);
    BufferHandle lobes = b.read(in.lobes, Access::UniformRead);
    b.read(in.table, Access::SampledRead);
    b.read(in.cosine_lut, Access::SampledRead);
    // An image the variant compiled for these parameters never touches (the sun mask without
    // traced lobes, the layers, the gather's lookup) is a 1x1 stand-in, bound for the layout's sake.
    const auto sized = [&](bool used, ImageFormat format) {
      return used ? ImageDesc{p.width, p.height, format} : ImageDesc{1, 1, format};
    };
    ImageHandle mask = traced ? b.read(sun_mask)
                              : b.write(b.create("sun-shadow-mask" + p.name_suffix, sized(false, ImageFormat::R32UI)), Access::StorageReadWrite);
    ImageHandle position = b.read(in.position), normal = b.read(in.normal), geometric = b.read(in.geometric),
                bary = b.read(in.barycentrics), background = b.read(in.background);
    out.diffuse = b.write(b.create("direct-diffuse" + p.name_suffix, sized(p.layers, ImageFormat::RGBA32F)));
    out.spec_lobe = b.write(b.create("direct-spec-lobe" + p.name_suffix, sized(p.layers, ImageFormat::RGBA32F)));
    out.spec_color = b.write(b.create("direct-spec-color" + p.name_suffix, sized(p.layers, ImageFormat::RGBA32F)));
    out.total = b.write(b.create("direct-radiance" + p.name_suffix, sized(true, ImageFormat::RGBA32F)));
    const ImageHandle lookup = b.write(b.create("indirect-lookup" + p.name_suffix, sized(p.lookup, ImageFormat::RGBA32UI)));
    if (p.lookup) out.lookup = lookup;
    return [=, o = out, lookup = lookup, table = in.table_texels, lut = in.cosine_lut_texels, scene = in.scene](PassContext& ctx) {
      static const vk::BindingDecl bindings[] = {
          {SGB_SG_DIRECT_BINDING_VERTICES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_SG_DIRECT_BINDING_TRIANGLES, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_SG_DIRECT_BINDING_MATERIALS, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_SG_DIRECT_BINDING_LOBES, VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER},
          {SGB_SG_DIRECT_BINDING_TABLE, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
          {SGB_SG_DIRECT_BINDING_POSITION, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_SG_DIRECT_BINDING_NORMAL, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_SG_DIRECT_BINDING_GEOMETRIC, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_SG_DIRECT_BINDING_BARY, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_SG_DIRECT_BINDING_BACKGROUND, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_SG_DIRECT_BINDING_DIFFUSE, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_SG_DIRECT_BINDING_SPEC_LOBE, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_SG_DIRECT_BINDING_SPEC_COLOR, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_SG_DIRECT_BINDING_TOTAL, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_SG_DIRECT_BINDING_SUN_MASK, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_SG_DIRECT_BINDING_LOOKUP, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_SG_DIRECT_BINDING_COSINE_LUT, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER},
      };
      const auto descriptors = [&] {
        return vk::DescriptorWriter()
                             .uniform_texel_buffer(SGB_SG_DIRECT_BINDING_VERTICES, scene.vertex_texels)
                             .uniform_texel_buffer(SGB_SG_DIRECT_BINDING_TRIANGLES, scene.triangle_texels)
                             .uniform_texel_buffer(SGB_SG_DIRECT_BINDING_MATERIALS, scene.material_texels)
                             .uniform_buffer(SGB_SG_DIRECT_BINDING_LOBES, ctx.buffer(lobes))
                             .uniform_texel_buffer(SGB_SG_DIRECT_BINDING_TABLE, table)
                             .storage_image(SGB_SG_DIRECT_BINDING_POSITION, ctx.view(position))
                             .storage_image(SGB_SG_DIRECT_BINDING_NORMAL, ctx.view(normal))
                             .storage_image(SGB_SG_DIRECT_BINDING_GEOMETRIC, ctx.view(geometric))
                             .storage_image(SGB_SG_DIRECT_BINDING_BARY, ctx.view(bary))
                             .storage_image(SGB_SG_DIRECT_BINDING_BACKGROUND, ctx.view(background))
                             .storage_image(SGB_SG_DIRECT_BINDING_DIFFUSE, ctx.view(o.diffuse))
                             .storage_image(SGB_SG_DIRECT_BINDING_SPEC_LOBE, ctx.view(o.spec_lobe))
                             .storage_image(SGB_SG_DIRECT_BINDING_SPEC_COLOR, ctx.view(o.spec_color))
                             .storage_image(SGB_SG_DIRECT_BINDING_TOTAL, ctx.view(o.total))
                             .storage_image(SGB_SG_DIRECT_BINDING_SUN_MASK, ctx.view(mask))
                             .storage_image(SGB_SG_DIRECT_BINDING_LOOKUP, ctx.view(lookup))
                             .uniform_texel_buffer(SGB_SG_DIRECT_BINDING_COSINE_LUT, lut);
      };
      // The shading on the geometry's tiles, the background variant on the others.
      dispatch_screen_tiles(ctx, dispatches, push, descriptors, [&](bool background) -> vk::ComputePipeline& {
        return ctx.pipeline("sg_direct", bindings, sizeof(gpu::SgDirectParams), background ? background_spec : spec);
      });
    };
  });
  return out;
}

}  // namespace sgb::passes
