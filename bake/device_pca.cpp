#include "bake/device_pca.h"

#include <fmt/format.h>

#include <algorithm>
#include <cstring>
#include <memory>

#include "core/error.h"
#include "passes/copy_passes.h"

namespace sgb::bake {

using namespace graph;

namespace {

BufferHandle add_pca_pass(Graph& g, const char* name, const char* shader, const char* output, uint64_t output_bytes,
                          BufferHandle x, BufferHandle mean, BufferHandle in, const gpu::PcaParams& params,
                          uint32_t groups) {
  BufferHandle out;
  g.add_pass(name, [&](PassBuilder& b) {
    BufferHandle xr = b.read(x), mr = b.read(mean), ir = b.read(in);
    out = b.write(b.create(output, BufferDesc{output_bytes, false}));
    return [=, result = out](PassContext& ctx) {
      static const vk::BindingDecl bindings[] = {
          {SGB_PCA_BINDING_X, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_PCA_BINDING_MEAN, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_PCA_BINDING_Q, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
          {SGB_PCA_BINDING_OUT, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
      };
      vk::ComputePipeline& pipeline = ctx.pipeline(shader, bindings, sizeof(gpu::PcaParams));
      ctx.bind(pipeline, vk::DescriptorWriter()
                             .storage_buffer(SGB_PCA_BINDING_X, ctx.buffer(xr))
                             .storage_buffer(SGB_PCA_BINDING_MEAN, ctx.buffer(mr))
                             .storage_buffer(SGB_PCA_BINDING_Q, ctx.buffer(ir))
                             .storage_buffer(SGB_PCA_BINDING_OUT, ctx.buffer(result)));
      ctx.push_constants(pipeline, params);
      ctx.dispatch(groups, 1);
    };
  });
  return out;
}

}  // namespace

BufferHandle add_pca_project_pass(Graph& g, BufferHandle x, BufferHandle mean, BufferHandle q,
                                  const gpu::PcaParams& p) {
  return add_pca_pass(g, "pca-project", "pca_project", "pca-z", uint64_t(p.rows) * p.block * sizeof(float), x, mean, q,
                      p, p.rows);
}

BufferHandle add_pca_accumulate_pass(Graph& g, BufferHandle x, BufferHandle mean, BufferHandle z,
                                     const gpu::PcaParams& p) {
  return add_pca_pass(g, "pca-accumulate", "pca_accumulate", "pca-y", uint64_t(p.block) * p.columns * sizeof(float), x,
                      mean, z, p, (p.columns + SGB_PCA_GROUP - 1) / SGB_PCA_GROUP);
}

DevicePcaProduct::DevicePcaProduct(vk::Context& context)
    : context_(context), allocator_(context), pipelines_(context), executor_(context, allocator_, pipelines_) {}

DevicePcaProduct::Result DevicePcaProduct::run(std::span<const float> x, std::span<const float> mean,
                                               std::span<const float> q, uint32_t rows, uint32_t columns,
                                               uint32_t block) {
  if (x.size() != uint64_t(rows) * columns || mean.size() != columns || q.size() != uint64_t(block) * columns ||
      rows == 0 || columns == 0 || block == 0)
    throw Error(fmt::format("device PCA: sizes do not fit: x {} (rows {} x columns {}), mean {}, q {} (block {})",
                            x.size(), rows, columns, mean.size(), q.size(), block));
  if (rows > 65535) throw Error(fmt::format("device PCA: {} rows in one batch; at most 65535 (one group per row)", rows));
  const uint64_t range = context_.properties().limits.maxStorageBufferRange;
  if (x.size_bytes() > range)
    throw Error(fmt::format("device PCA: the batch is {} bytes, over maxStorageBufferRange ({}); use fewer rows",
                            x.size_bytes(), range));
  // Padded with zeros to the shaders' multiples (shared/pca.h): columns to 4, the block to the chunk.
  const uint32_t pc = (columns + 3u) / 4u * 4u;
  const uint32_t pb = (block + SGB_PCA_CHUNK - 1u) / SGB_PCA_CHUNK * SGB_PCA_CHUNK;
  std::vector<float> xp, mp, qp;
  if (pc != columns || pb != block) {
    xp.assign(uint64_t(rows) * pc, 0.0f);
    mp.assign(pc, 0.0f);
    qp.assign(uint64_t(pb) * pc, 0.0f);
    for (uint32_t r = 0; r < rows; ++r) std::copy_n(x.data() + uint64_t(r) * columns, columns, xp.data() + uint64_t(r) * pc);
    std::copy(mean.begin(), mean.end(), mp.begin());
    for (uint32_t v = 0; v < block; ++v) std::copy_n(q.data() + uint64_t(v) * columns, columns, qp.data() + uint64_t(v) * pc);
    x = xp, mean = mp, q = qp;
  }
  std::vector<std::unique_ptr<vk::Buffer>> staging;
  std::vector<std::unique_ptr<ImportedPhysical>> physical;
  Graph g;
  const auto upload = [&](const char* name, std::span<const float> data) {
    staging.push_back(std::make_unique<vk::Buffer>(context_, allocator_, data.size_bytes(),
                                                   VK_BUFFER_USAGE_TRANSFER_SRC_BIT, vk::MemoryUsage::Upload, name));
    std::memcpy(staging.back()->mapped(), data.data(), data.size_bytes());
    physical.push_back(std::make_unique<ImportedPhysical>(ImportedPhysical{staging.back().get(), nullptr, Access::HostWrite}));
    const BufferHandle src =
        g.import(std::string(name) + "-staging", BufferDesc{data.size_bytes(), true}, physical.back().get(), Access::HostWrite);
    return passes::add_upload_pass(g, std::string("upload-") + name, src, name);
  };
  const BufferHandle xb = upload("pca-x", x), mb = upload("pca-mean", mean), qb = upload("pca-q", q);
  const gpu::PcaParams params{rows, pc, pb, 0};
  const BufferHandle z = add_pca_project_pass(g, xb, mb, qb, params);
  const BufferHandle y = add_pca_accumulate_pass(g, xb, mb, z, params);
  const BufferHandle z_back = passes::add_buffer_readback_pass(g, "readback-z", z);
  const BufferHandle y_back = passes::add_buffer_readback_pass(g, "readback-y", y);
  const ExecutionReport report = executor_.execute(g);
  Result r;
  for (const PassTiming& t : report.passes) {
    if (t.name == "pca-project") r.project_ms = t.gpu_ms;
    if (t.name == "pca-accumulate") r.accumulate_ms = t.gpu_ms;
  }
  r.z.resize(uint64_t(rows) * block);
  r.y.resize(uint64_t(block) * columns);
  const float* zd = static_cast<const float*>(executor_.mapped(g, z_back));
  const float* yd = static_cast<const float*>(executor_.mapped(g, y_back));
  for (uint32_t row = 0; row < rows; ++row) std::copy_n(zd + uint64_t(row) * pb, block, r.z.data() + uint64_t(row) * block);
  for (uint32_t v = 0; v < block; ++v) std::copy_n(yd + uint64_t(v) * pc, columns, r.y.data() + uint64_t(v) * columns);
  return r;
}

}  // namespace sgb::bake
