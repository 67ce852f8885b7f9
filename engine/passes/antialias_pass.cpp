#include "passes/antialias_pass.h"

#include "core/error.h"
#include "graph/graph_executor.h"
#include "shared/antialias.h"

namespace sgb::passes {

using namespace graph;

static_assert(SGB_AA_GROUP_X == 8 && SGB_AA_GROUP_Y == 8, "aa_layer_pitch pads to 8 rows");

AaPlan add_aa_classify_pass(Graph& g, const AaClassifyInputs& in, const AaClassifyParams& p) {
  gpu::AaClassifyParams push{};
  push.width = p.width;
  push.height = p.height;
  push.samples = p.samples;
  push.uniform_samples = p.uniform ? 1u : 0u;
  push.normal_cos = p.normal_cos;
  push.plane_distance = p.plane_distance;
  push.contrast = p.contrast;
  const uint32_t tiles_x = (p.width + SGB_AA_GROUP_X - 1) / SGB_AA_GROUP_X, tiles_y = (p.height + SGB_AA_GROUP_Y - 1) / SGB_AA_GROUP_Y;
  const uint32_t pitch = aa_layer_pitch(p.height);
  AaPlan plan;
  ImageHandle tiles;
  g.add_pass("aa-classify", [&](PassBuilder& b) {
    ImageHandle position = b.read(in.position), normal = b.read(in.normal), geometric = b.read(in.geometric),
                direct = b.read(in.direct);
    tiles = b.write(b.create("aa-tiles", ImageDesc{tiles_x, tiles_y, ImageFormat::R32UI}));
    plan.pixels = b.write(b.create("aa-pixels", ImageDesc{p.width, p.height, ImageFormat::R32UI}));
    return [=, t = tiles, px = plan.pixels](PassContext& ctx) {
      static const vk::BindingDecl bindings[] = {
          {SGB_AA_CLASSIFY_BINDING_POSITION, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_AA_CLASSIFY_BINDING_NORMAL, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_AA_CLASSIFY_BINDING_GEOMETRIC, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_AA_CLASSIFY_BINDING_DIRECT, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_AA_CLASSIFY_BINDING_TILES, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_AA_CLASSIFY_BINDING_PIXELS, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
      };
      vk::ComputePipeline& pipeline = ctx.pipeline("aa_classify", bindings, sizeof(gpu::AaClassifyParams));
      ctx.bind(pipeline, vk::DescriptorWriter()
                             .storage_image(SGB_AA_CLASSIFY_BINDING_POSITION, ctx.view(position))
                             .storage_image(SGB_AA_CLASSIFY_BINDING_NORMAL, ctx.view(normal))
                             .storage_image(SGB_AA_CLASSIFY_BINDING_GEOMETRIC, ctx.view(geometric))
                             .storage_image(SGB_AA_CLASSIFY_BINDING_DIRECT, ctx.view(direct))
                             .storage_image(SGB_AA_CLASSIFY_BINDING_TILES, ctx.view(t))
                             .storage_image(SGB_AA_CLASSIFY_BINDING_PIXELS, ctx.view(px)));
      ctx.push_constants(pipeline, push);
      ctx.dispatch(tiles_x, tiles_y);
    };
  });
  g.add_pass("aa-scan", [&](PassBuilder& b) {
    ImageHandle t = b.read(tiles);
    plan.offsets = b.write(b.create("aa-offsets", ImageDesc{tiles_x, tiles_y + 1, ImageFormat::R32UI}));
    gpu::AaScanParams sp{tiles_x, tiles_y, 0u, 0u};
    return [=, o = plan.offsets](PassContext& ctx) {
      static const vk::BindingDecl bindings[] = {
          {SGB_AA_SCAN_BINDING_TILES, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_AA_SCAN_BINDING_OFFSETS, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
      };
      vk::ComputePipeline& pipeline = ctx.pipeline("aa_scan", bindings, sizeof(gpu::AaScanParams));
      ctx.bind(pipeline, vk::DescriptorWriter()
                             .storage_image(SGB_AA_SCAN_BINDING_TILES, ctx.view(t))
                             .storage_image(SGB_AA_SCAN_BINDING_OFFSETS, ctx.view(o)));
      ctx.push_constants(pipeline, sp);
      ctx.dispatch(1, 1);
    };
  });
  g.add_pass("aa-scatter", [&](PassBuilder& b) {
    ImageHandle px = b.read(plan.pixels), o = b.read(plan.offsets);
    plan.list = b.write(b.create("aa-list", ImageDesc{p.width, pitch, ImageFormat::R32UI}));
    gpu::AaScatterParams sp{p.width, p.height, pitch, tiles_x};
    return [=, l = plan.list](PassContext& ctx) {
      static const vk::BindingDecl bindings[] = {
          {SGB_AA_SCATTER_BINDING_PIXELS, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_AA_SCATTER_BINDING_OFFSETS, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_AA_SCATTER_BINDING_LIST, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
      };
      vk::ComputePipeline& pipeline = ctx.pipeline("aa_scatter", bindings, sizeof(gpu::AaScatterParams));
      ctx.bind(pipeline, vk::DescriptorWriter()
                             .storage_image(SGB_AA_SCATTER_BINDING_PIXELS, ctx.view(px))
                             .storage_image(SGB_AA_SCATTER_BINDING_OFFSETS, ctx.view(o))
                             .storage_image(SGB_AA_SCATTER_BINDING_LIST, ctx.view(l)));
      ctx.push_constants(pipeline, sp);
      ctx.dispatch(tiles_x, pitch / SGB_AA_GROUP_Y);
    };
  });
  return plan;
}

AaAccumulateOutputs add_aa_accumulate_pass(Graph& g, ImageHandle sum_in, ImageHandle layers_in, const AaPlan& plan,
                                           uint32_t width, uint32_t height, uint32_t first_layer, uint32_t layer_count,
                                           bool last, const std::string& name, ImageHandle addend_in, float mean_weight) {
  if (addend_in.valid() && !last) throw Error("aa-accumulate: an addend only in the last batch");
  gpu::AaAccumulateParams push{};
  push.width = width;
  push.height = height;
  push.first_layer = first_layer;
  push.layers = layer_count;
  push.last = last ? 1u : 0u;
  push.add = addend_in.valid() ? 1u : 0u;
  push.mean_weight = mean_weight;
  AaAccumulateOutputs out;
  g.add_pass(name, [&](PassBuilder& b) {
    ImageHandle sum = b.read(sum_in), layers = b.read(layers_in), pixels = b.read(plan.pixels),
                offsets = b.read(plan.offsets);
    // Without an addend the binding gets the sum's view, which the shader then never reads.
    ImageHandle addend = addend_in.valid() ? b.read(addend_in) : sum;
    out.radiance = b.write(b.create(name + "-radiance", ImageDesc{width, height, ImageFormat::RGBA32F}));
    out.count = b.write(b.create(name + "-count", ImageDesc{last ? width : 1u, last ? height : 1u, ImageFormat::R32F}));
    return [=, o = out](PassContext& ctx) {
      static const vk::BindingDecl bindings[] = {
          {SGB_AA_ACCUMULATE_BINDING_SUM, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_AA_ACCUMULATE_BINDING_LAYERS, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_AA_ACCUMULATE_BINDING_PIXELS, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_AA_ACCUMULATE_BINDING_OUT, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_AA_ACCUMULATE_BINDING_COUNT, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_AA_ACCUMULATE_BINDING_ADDEND, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
          {SGB_AA_ACCUMULATE_BINDING_OFFSETS, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE},
      };
      vk::ComputePipeline& pipeline = ctx.pipeline("aa_accumulate", bindings, sizeof(gpu::AaAccumulateParams));
      ctx.bind(pipeline, vk::DescriptorWriter()
                             .storage_image(SGB_AA_ACCUMULATE_BINDING_SUM, ctx.view(sum))
                             .storage_image(SGB_AA_ACCUMULATE_BINDING_LAYERS, ctx.view(layers))
                             .storage_image(SGB_AA_ACCUMULATE_BINDING_PIXELS, ctx.view(pixels))
                             .storage_image(SGB_AA_ACCUMULATE_BINDING_OFFSETS, ctx.view(offsets))
                             .storage_image(SGB_AA_ACCUMULATE_BINDING_OUT, ctx.view(o.radiance))
                             .storage_image(SGB_AA_ACCUMULATE_BINDING_COUNT, ctx.view(o.count))
                             .storage_image(SGB_AA_ACCUMULATE_BINDING_ADDEND, ctx.view(addend)));
      ctx.push_constants(pipeline, push);
      ctx.dispatch((width + SGB_AA_GROUP_X - 1) / SGB_AA_GROUP_X, (height + SGB_AA_GROUP_Y - 1) / SGB_AA_GROUP_Y);
    };
  });
  return out;
}

}  // namespace sgb::passes
