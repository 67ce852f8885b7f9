// The PCA on the device; the steps are numbered as in bake/pca.h, the kernels are shaders/pca_*.comp.
#include "bake/device_pca.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <memory>
#include <numbers>

#include "core/error.h"
#include "passes/copy_passes.h"

namespace sgb::bake {

using namespace graph;

namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

uint32_t round_up(uint32_t v, uint32_t multiple) { return (v + multiple - 1) / multiple * multiple; }
uint32_t groups(uint64_t items, uint32_t per_group) { return uint32_t((items + per_group - 1) / per_group); }

// One buffer of a compute pass at its binding. A written one with create_bytes > 0 is a new transient
// of that size named create_name (written whole); other written ones are read and written.
struct Bound {
  uint32_t binding;
  BufferHandle buffer;
  const char* create_name = nullptr;
  uint64_t create_bytes = 0;
};

// Declares a compute pass that reads `reads` and writes `writes` (their next versions are returned in
// order), binding each at its binding.
template <class Params>
std::vector<BufferHandle> add_compute_pass(Graph& g, const std::string& name, const char* shader,
                                           const std::vector<Bound>& reads, const std::vector<Bound>& writes,
                                           const Params& params, uint32_t gx, uint32_t gy = 1, uint32_t gz = 1) {
  std::vector<BufferHandle> out;
  g.add_pass(name, [&](PassBuilder& b) {
    std::vector<Bound> all;
    for (const Bound& r : reads) all.push_back({r.binding, b.read(r.buffer)});
    for (const Bound& w : writes) {
      if (w.create_bytes > 0)
        out.push_back(b.write(b.create(w.create_name, BufferDesc{w.create_bytes, false}), Access::StorageWrite));
      else
        out.push_back(b.write(w.buffer, Access::StorageReadWrite));
      all.push_back({w.binding, out.back()});
    }
    return [=](PassContext& ctx) {
      std::vector<vk::BindingDecl> bindings;
      vk::DescriptorWriter writer;
      for (const Bound& e : all) {
        bindings.push_back({e.binding, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER});
        writer.storage_buffer(e.binding, ctx.buffer(e.buffer));
      }
      vk::ComputePipeline& pipeline = ctx.pipeline(shader, bindings, sizeof(Params));
      ctx.bind(pipeline, writer);
      ctx.push_constants(pipeline, params);
      ctx.dispatch(gx, gy, gz);
    };
  });
  return out;
}

// A device buffer that outlives graphs (imported into each; the executor tracks its last access).
class DeviceArray {
 public:
  DeviceArray(vk::Context& context, vk::Allocator& allocator, std::string name, uint64_t bytes)
      : name_(std::move(name)),
        buffer_(context, allocator, bytes,
                VK_BUFFER_USAGE_STORAGE_BUFFER_BIT | VK_BUFFER_USAGE_TRANSFER_SRC_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT,
                vk::MemoryUsage::DeviceLocal, name_) {
    physical_.buffer = &buffer_;
  }
  BufferHandle import(Graph& g) {
    return g.import(name_, BufferDesc{buffer_.size_bytes(), false}, &physical_, physical_.last_access);
  }
  uint64_t size_bytes() const { return buffer_.size_bytes(); }
  const std::string& name() const { return name_; }

 private:
  std::string name_;
  vk::Buffer buffer_;
  ImportedPhysical physical_;
};

// Host-visible memory the host fills before a graph reads it.
class Staging {
 public:
  Staging(vk::Context& context, vk::Allocator& allocator, std::string name, uint64_t bytes)
      : name_(std::move(name)),
        buffer_(context, allocator, bytes, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, vk::MemoryUsage::Upload, name_) {
    physical_.buffer = &buffer_;
    std::memset(buffer_.mapped(), 0, bytes);
  }
  BufferHandle import(Graph& g) {
    return g.import(name_, BufferDesc{buffer_.size_bytes(), true}, &physical_, Access::HostWrite);
  }
  template <class T>
  T* data() {
    return static_cast<T*>(buffer_.mapped());
  }

 private:
  std::string name_;
  vk::Buffer buffer_;
  ImportedPhysical physical_;
};

// Zeroes `target` (fill, a transfer write); returns its next version.
BufferHandle add_clear_pass(Graph& g, const std::string& name, BufferHandle target) {
  BufferHandle out;
  g.add_pass(name, [&](PassBuilder& b) {
    out = b.write(target, Access::TransferWrite);
    return [dst = out](PassContext& ctx) { vkCmdFillBuffer(ctx.cmd(), ctx.buffer(dst), 0, VK_WHOLE_SIZE, 0); };
  });
  return out;
}

// Copies `data` into `target` through a temporary staging buffer (one graph).
template <class T>
void upload(GraphExecutor& executor, DeviceArray& target, const std::string& name, std::span<const T> data) {
  Staging staging(executor.context(), executor.allocator(), name + "-staging", target.size_bytes());
  std::memcpy(staging.data<T>(), data.data(), std::min<uint64_t>(data.size_bytes(), target.size_bytes()));
  Graph g;
  const BufferHandle dst = passes::add_upload_pass(g, "upload-" + name, staging.import(g), target.import(g));
  g.export_resource(dst, Access::StorageRead);
  executor.execute(g);
}

// Copies `source` back (one graph): its first `count` values.
template <class T>
std::vector<T> read_back(GraphExecutor& executor, DeviceArray& source, const std::string& name, uint64_t count) {
  Graph g;
  const BufferHandle back = passes::add_buffer_readback_pass(g, "readback-" + name, source.import(g));
  executor.execute(g);
  const T* p = static_cast<const T*>(executor.mapped(g, back));
  return std::vector<T>(p, p + count);
}

void check_float64(vk::Context& context) {
  VkPhysicalDeviceFeatures features{};
  vkGetPhysicalDeviceFeatures(context.physical_device(), &features);
  if (!features.shaderFloat64)
    throw Error(fmt::format("device PCA: {} lacks shaderFloat64, which the PCA's sums and small steps need; use the "
                            "host PCA (pca_power_iteration) or another device",
                            context.device_info().name));
}

// The batch geometry shared by the PCA and the projection: columns padded to 4 floats, rows per batch
// from the byte budget, the binding range, the project kernel's dispatch limit and lavapipe's loop limit.
struct Batching {
  uint32_t columns = 0;      // the source's
  uint32_t columns_pad = 0;  // a multiple of 4
  uint32_t block_pad = 0;    // Z's row length, a multiple of SGB_PCA_CHUNK
  uint64_t batch_rows = 0;
};

Batching plan_batches(vk::Context& context, const RowSource& source, uint32_t block, const DevicePcaSettings& st) {
  Batching p;
  p.columns = source.columns();
  p.columns_pad = round_up(p.columns, 4);
  p.block_pad = round_up(block, SGB_PCA_CHUNK);
  const uint64_t range = context.properties().limits.maxStorageBufferRange;
  const uint64_t row_bytes = uint64_t(p.columns_pad) * sizeof(float);
  const uint64_t budget = std::min(st.max_batch_bytes, range);
  if (row_bytes > budget)
    throw Error(fmt::format("device PCA of {}: one row of {} columns is {} bytes, over the batch budget of {} bytes "
                            "(DevicePcaSettings::max_batch_bytes {}, maxStorageBufferRange {} on {}); raise "
                            "max_batch_bytes or use the host PCA",
                            source.name(), p.columns, row_bytes, budget, st.max_batch_bytes, range,
                            context.device_info().name));
  const uint64_t block_bytes = uint64_t(p.block_pad) * p.columns_pad * sizeof(double);
  if (block_bytes > range)
    throw Error(fmt::format("device PCA of {}: the block of {} float64 vectors of {} columns is {} bytes, over "
                            "maxStorageBufferRange ({}) on {}; use fewer components or the host PCA",
                            source.name(), p.block_pad, p.columns, block_bytes, range, context.device_info().name));
  // lavapipe ends a shader invocation's loops after 65,535 iterations of all of them together
  // (pca_orthonormalise.comp): the data-pass kernels loop over the columns (pca-project) and the
  // batch's rows (pca-mean, pca-accumulate) once, so both stay well below it.
  constexpr uint64_t kMaxLoop = 32768;
  if (p.columns_pad / 4 > kMaxLoop)
    throw Error(fmt::format("device PCA of {}: {} columns; the device kernels handle at most {} (lavapipe's loop "
                            "limit); use the host PCA",
                            source.name(), p.columns, 4 * kMaxLoop));
  const uint64_t dispatch_rows = uint64_t(context.properties().limits.maxComputeWorkGroupCount[0]) * SGB_PCA_GROUP /
                                 (p.block_pad / SGB_PCA_PROJECT_VECTORS) * SGB_PCA_PROJECT_ROWS;
  const uint64_t z_rows = range / (uint64_t(p.block_pad) * sizeof(double));
  p.batch_rows = std::min({budget / row_bytes, dispatch_rows, z_rows, kMaxLoop, source.rows()});
  return p;
}

// Streams the source's rows into the staging buffer (rows padded to columns_pad, the padding left at
// zero) and hands each full batch, and the last one, to flush(first_row, rows, last): the device batch
// does not depend on how the source splits its batches.
template <class Flush>
void stream_rows(const RowSource& source, const Batching& p, Staging& staging, Flush&& flush) {
  float* x = staging.data<float>();
  uint64_t first = 0, filled = 0;
  const uint64_t n = source.rows();
  visit_all_rows(source, p.batch_rows, [&](const RowBatch& batch) {
    for (uint64_t r = 0; r < batch.row_count; ++r) {
      std::memcpy(x + filled * p.columns_pad, batch.values.data() + r * p.columns, p.columns * sizeof(float));
      if (++filled == p.batch_rows || first + filled == n) {
        flush(first, filled, first + filled == n);
        first += filled;
        filled = 0;
      }
    }
  });
}

// The kernels as passes. Step numbers are pca.h's.

// Step 1, one batch: "pca-mean".
struct MeanOutputs {
  BufferHandle sum, mean;
};
MeanOutputs add_pca_mean_pass(Graph& g, BufferHandle x, BufferHandle sum, BufferHandle mean,
                              const gpu::PcaParams& params) {
  const auto out = add_compute_pass(g, "pca-mean", "pca_mean", {{SGB_PCA_BINDING_X, x}},
                                    {{SGB_PCA_BINDING_MEAN, sum}, {SGB_PCA_BINDING_Q, mean}}, params,
                                    groups(params.columns / 4, SGB_PCA_GROUP));
  return {out[0], out[1]};
}

// Steps 3b and 3d: "pca-gram", G = scale A B^T into the state.
BufferHandle add_pca_gram_pass(Graph& g, const std::string& name, BufferHandle a, BufferHandle b, BufferHandle state,
                               const gpu::PcaSmallParams& params) {
  return add_compute_pass(g, name, "pca_gram", {{SGB_PCA_BINDING_A, a}, {SGB_PCA_BINDING_B, b}},
                          {{SGB_PCA_BINDING_STATE, state}}, params, groups(params.count_a, 4),
                          groups(params.count_b, 4))[0];
}

}  // namespace

BufferHandle add_pca_project_pass(Graph& g, BufferHandle x, BufferHandle mean, BufferHandle q,
                                  const gpu::PcaParams& p, uint32_t z_rows) {
  const uint64_t tiles = uint64_t(groups(p.rows, SGB_PCA_PROJECT_ROWS)) * (p.block / SGB_PCA_PROJECT_VECTORS);
  return add_compute_pass(g, "pca-project", "pca_project",
                          {{SGB_PCA_BINDING_X, x}, {SGB_PCA_BINDING_MEAN, mean}, {SGB_PCA_BINDING_Q, q}},
                          {{SGB_PCA_BINDING_OUT, {}, "pca-z", uint64_t(z_rows) * p.block * sizeof(double)}}, p,
                          groups(tiles, SGB_PCA_GROUP))[0];
}

PcaAccumulateOutputs add_pca_accumulate_pass(Graph& g, BufferHandle x, BufferHandle mean, BufferHandle z,
                                             BufferHandle y, BufferHandle variance, const gpu::PcaParams& p) {
  const auto out = add_compute_pass(g, "pca-accumulate", "pca_accumulate",
                                    {{SGB_PCA_BINDING_X, x}, {SGB_PCA_BINDING_MEAN, mean}, {SGB_PCA_BINDING_Q, z}},
                                    {{SGB_PCA_BINDING_OUT, y}, {SGB_PCA_BINDING_VARIANCE, variance}}, p,
                                    groups(p.columns / 4, SGB_PCA_GROUP * SGB_PCA_ACCUMULATE_COLUMNS4),
                                    p.block / SGB_PCA_ACCUMULATE_VECTORS);
  return {out[0], out[1]};
}

namespace {

// The executor and what it allocates from; declared before the buffers, so that they go first.
struct DeviceRuntime {
  explicit DeviceRuntime(vk::Context& context) : allocator(context), pipelines(context), executor(context, allocator, pipelines) {}
  vk::Allocator allocator;
  vk::PipelineCache pipelines;
  GraphExecutor executor;
};

}  // namespace

PcaResult device_pca_power_iteration(vk::Context& context, const RowSource& source, const PcaOptions& options,
                                     const DevicePcaSettings& settings) {
  const auto start = Clock::now();
  check_pca_options(source, options);
  const uint64_t n = source.rows();
  const uint32_t m = source.columns();
  const uint32_t k = options.components;
  const uint32_t b = uint32_t(std::min<uint64_t>(uint64_t(k) + options.oversampling, m));
  if (b > SGB_PCA_MAX_BLOCK)
    throw InputError(fmt::format("device PCA of {}: a block of {} vectors (components {} + oversampling {}); the device's "
                                 "small steps hold at most {} (SGB_PCA_MAX_BLOCK); ask for fewer or use the host PCA",
                                 source.name(), b, k, options.oversampling, SGB_PCA_MAX_BLOCK));
  check_float64(context);
  const Batching p = plan_batches(context, source, b, settings);
  const uint32_t mp = p.columns_pad, bp = p.block_pad;
  const double inv_n = 1.0 / double(n);

  DeviceRuntime rt(context);
  GraphExecutor& executor = rt.executor;
  std::vector<std::unique_ptr<DeviceArray>> arrays;
  const auto array = [&](const char* name, uint64_t bytes) -> DeviceArray& {
    arrays.push_back(std::make_unique<DeviceArray>(context, rt.allocator, name, bytes));
    return *arrays.back();
  };
  const uint64_t block_bytes = uint64_t(bp) * mp * sizeof(double);
  DeviceArray& mean_sum = array("pca-mean-sum", uint64_t(mp) * sizeof(double));
  DeviceArray& mean = array("pca-mean", uint64_t(mp) * sizeof(double));
  DeviceArray& q = array("pca-q", block_bytes);
  DeviceArray& y = array("pca-y", block_bytes);
  DeviceArray& variance = array("pca-variance", uint64_t(mp) * sizeof(double));
  DeviceArray& cu = array("pca-cu", block_bytes);
  DeviceArray& r = array("pca-r", block_bytes);
  DeviceArray* u[2] = {&array("pca-u-even", block_bytes), &array("pca-u-odd", block_bytes)};
  DeviceArray& state = array("pca-state", SGB_PCA_STATE_SIZE * sizeof(double));
  DeviceArray& stats = array("pca-stats", SGB_PCA_STATS_SIZE * sizeof(double));
  Staging staging(context, rt.allocator, "pca-x-staging", p.batch_rows * mp * sizeof(float));
  {
    // Everything starts at zero: the padding rows and columns must be, and the first iteration's
    // angle kernels read a previous block that does not exist yet.
    Graph g;
    for (const auto& a : arrays) g.export_resource(add_clear_pass(g, "clear-" + a->name(), a->import(g)), Access::StorageRead);
    executor.execute(g);
  }
  const auto small_params = [&](uint32_t mode, uint32_t it) {
    gpu::PcaSmallParams s{};
    s.columns = mp;
    s.block = b;
    s.components = k;
    s.iteration = it;
    s.seed = options.seed;
    s.mode = mode;
    s.real_columns = m;
    s.scale = inv_n;
    s.zero_ratio = options.zero_eigenvalue_ratio;
    return s;
  };
  const auto gram_params = [&](uint32_t it, uint32_t count, uint32_t offset, double scale) {
    gpu::PcaSmallParams s = small_params(0, it);
    s.count_a = s.count_b = count;
    s.out_offset = offset;
    s.scale = scale;
    return s;
  };

  PcaResult result;
  result.rows = n;
  result.columns = m;
  result.components = k;
  result.block = b;

  // 1. Mean pass.
  stream_rows(source, p, staging, [&](uint64_t first, uint64_t rows, bool last) {
    Graph g;
    const BufferHandle x = passes::add_upload_pass(g, "upload-pca-x", staging.import(g), "pca-x");
    const uint32_t flags = (first == 0 ? SGB_PCA_FLAG_FIRST_BATCH : 0u) | (last ? SGB_PCA_FLAG_LAST_BATCH : 0u);
    const MeanOutputs out = add_pca_mean_pass(g, x, mean_sum.import(g), mean.import(g),
                                              gpu::PcaParams{uint32_t(rows), mp, bp, flags, inv_n, 0.0});
    for (BufferHandle h : {out.sum, out.mean}) g.export_resource(h, Access::StorageRead);
    executor.execute(g);
  });
  result.mean = read_back<double>(executor, mean, "pca-mean", m);
  if (!std::all_of(result.mean.begin(), result.mean.end(), [](double v) { return std::isfinite(v); }))
    throw_if_not_finite(source, p.batch_rows);
  result.mean_ms = ms_since(start);

  // 2 and 3f: Q = orthonormalise(start block or CU) on the device; the host reads only the stats.
  const auto orthonormalise = [&](uint32_t mode, uint32_t it) {
    Graph g;
    BufferHandle vectors = cu.import(g), qh = q.import(g), st = state.import(g), sts = stats.import(g);
    // A pass per vector (pca_orthonormalise.comp says why), after one that prepares the block.
    for (uint32_t step = 0; step <= b; ++step) {
      gpu::PcaSmallParams params = small_params(mode, it);
      params.count_a = step;
      const auto out = add_compute_pass(
          g, step == 0 ? std::string("pca-orthonormalise-prepare") : fmt::format("pca-orthonormalise-{}", step - 1),
          "pca_orthonormalise", {},
          {{SGB_PCA_BINDING_A, vectors}, {SGB_PCA_BINDING_B, qh}, {SGB_PCA_BINDING_STATE, st},
           {SGB_PCA_BINDING_STATS, sts}},
          params, 1);
      vectors = out[0], qh = out[1], st = out[2], sts = out[3];
    }
    for (BufferHandle h : {vectors, qh, st}) g.export_resource(h, Access::StorageRead);
    const BufferHandle back = passes::add_buffer_readback_pass(g, "readback-pca-stats", sts);
    executor.execute(g);
    const double failed = static_cast<const double*>(executor.mapped(g, back))[SGB_PCA_STATS_ORTHO_FAILED];
    if (failed != 0.0)
      throw Error(fmt::format("device PCA: cannot orthonormalise block vector {} of {} in {} dimensions (8 random "
                              "replacements vanished, or lavapipe's loop limit cut the kernel short); this is a bug",
                              uint32_t(failed) - 1, b, m));
  };
  orthonormalise(SGB_PCA_MODE_START, 0);

  uint32_t nonzero_prev = 0;
  for (uint32_t it = 1;; ++it) {
    PcaIteration log;
    log.iteration = it;
    DeviceArray& u_now = *u[it & 1];
    DeviceArray& u_before = *u[(it + 1) & 1];

    // 3a. Data pass: Y = sum over batches of Z^T Xc with Z = Xc Q^T (and, on the first pass, the variance).
    const auto pass_start = Clock::now();
    stream_rows(source, p, staging, [&](uint64_t first, uint64_t rows, bool) {
      Graph g;
      const BufferHandle x = passes::add_upload_pass(g, "upload-pca-x", staging.import(g), "pca-x");
      const BufferHandle mf = mean.import(g);
      const uint32_t flags = (first == 0 ? SGB_PCA_FLAG_FIRST_BATCH : 0u) | (it == 1 ? SGB_PCA_FLAG_VARIANCE : 0u);
      const gpu::PcaParams params{uint32_t(rows), mp, bp, flags, inv_n, 0.0};
      const BufferHandle z = add_pca_project_pass(g, x, mf, q.import(g), params, uint32_t(p.batch_rows));
      const PcaAccumulateOutputs out = add_pca_accumulate_pass(g, x, mf, z, y.import(g), variance.import(g), params);
      g.export_resource(out.y, Access::StorageRead);
      g.export_resource(out.variance, Access::StorageRead);
      executor.execute(g);
    });
    log.pass_ms = ms_since(pass_start);
    const auto small_start = Clock::now();

    Graph g;
    BufferHandle st = state.import(g), sts = stats.import(g), un = u_now.import(g), cuh = cu.import(g);
    const BufferHandle qh = q.import(g), yh = y.import(g), var = variance.import(g);
    // 3b. H = Q Y^T / rows (b x b); pca-small symmetrises it.
    st = add_pca_gram_pass(g, "pca-gram-h", qh, yh, st, gram_params(it, b, SGB_PCA_STATE_H, inv_n));
    // 3c. Rayleigh-Ritz: H = V diag(theta) V^T, descending; U = V^T Q, CU = V^T Y / rows.
    auto out = add_compute_pass(g, "pca-small-ritz", "pca_small", {{SGB_PCA_BINDING_D, var}},
                                {{SGB_PCA_BINDING_STATE, st}, {SGB_PCA_BINDING_STATS, sts}},
                                small_params(SGB_PCA_MODE_RITZ, it), 1);
    st = out[0], sts = out[1];
    out = add_compute_pass(g, "pca-ritz", "pca_ritz",
                           {{SGB_PCA_BINDING_A, qh}, {SGB_PCA_BINDING_B, yh}, {SGB_PCA_BINDING_STATE, st}},
                           {{SGB_PCA_BINDING_C, un}, {SGB_PCA_BINDING_D, cuh}}, small_params(SGB_PCA_MODE_RITZ, it),
                           groups(mp / 4, SGB_PCA_GROUP), groups(b, 8), 2);
    un = out[0], cuh = out[1];
    // 3d. Convergence: the largest principal angle between this and the previous top-n subspace.
    if (it > 1) {
      gpu::PcaSmallParams residual = small_params(SGB_PCA_MODE_ANGLE, it);
      residual.count_a = k;
      const BufferHandle rh = add_compute_pass(g, "pca-residual", "pca_residual",
                                               {{SGB_PCA_BINDING_A, un}, {SGB_PCA_BINDING_B, u_before.import(g)},
                                                {SGB_PCA_BINDING_STATE, st}},
                                               {{SGB_PCA_BINDING_C, r.import(g)}}, residual, k)[0];
      g.export_resource(rh, Access::StorageRead);
      st = add_pca_gram_pass(g, "pca-gram-r", rh, rh, st, gram_params(it, k, SGB_PCA_STATE_G, 1.0));
      gpu::PcaSmallParams angle = small_params(SGB_PCA_MODE_ANGLE, it);
      angle.count_b = k;  // G's row length in the state
      out = add_compute_pass(g, "pca-small-angle", "pca_small", {{SGB_PCA_BINDING_D, var}},
                             {{SGB_PCA_BINDING_STATE, st}, {SGB_PCA_BINDING_STATS, sts}}, angle, 1);
      st = out[0], sts = out[1];
    }
    for (BufferHandle h : {st, un, cuh}) g.export_resource(h, Access::StorageRead);
    const BufferHandle back = passes::add_buffer_readback_pass(g, "readback-pca-stats", sts);
    executor.execute(g);
    const double* sv = static_cast<const double*>(executor.mapped(g, back));
    if (sv[SGB_PCA_STATS_RITZ_FAILED] != 0.0)
      throw Error(fmt::format("device PCA of {}: cyclic Jacobi on the {}x{} Rayleigh-Ritz matrix did not converge in "
                              "100 sweeps (iteration {}); is the data finite?",
                              source.name(), b, b, it));
    const std::vector<double> theta(sv + SGB_PCA_STATS_THETA, sv + SGB_PCA_STATS_THETA + b);
    const uint32_t nonzero = uint32_t(sv[SGB_PCA_STATS_NONZERO]);
    log.nonzero_components = nonzero;
    if (it == 1) result.total_variance = sv[SGB_PCA_STATS_TOTAL_VARIANCE];
    bool converged = false;
    if (it > 1) {
      const double change = sv[SGB_PCA_STATS_CHANGE];
      double angle = std::numbers::pi / 2;  // the numerical rank changed: the subspaces are not comparable
      if (nonzero == nonzero_prev && nonzero > 0) {
        if (sv[SGB_PCA_STATS_ANGLE_FAILED] != 0.0)
          throw Error(fmt::format("device PCA of {}: cyclic Jacobi on the {}x{} principal-angle matrix did not "
                                  "converge in 100 sweeps (iteration {})",
                                  source.name(), nonzero, nonzero, it));
        angle = std::asin(std::min(1.0, std::sqrt(std::max(0.0, sv[SGB_PCA_STATS_SIN2]))));
      } else if (nonzero == nonzero_prev) {
        angle = 0.0;
      }
      log.eigenvalue_change = change;
      log.angle_rad = angle;
      converged = nonzero == nonzero_prev && change <= options.eigenvalue_tolerance &&
                  angle <= options.angle_tolerance_rad;
    }

    // 3e. Stop: the output is the Ritz pairs of this pass.
    if (converged || it >= options.max_iterations) {
      const std::vector<double> vectors = read_back<double>(executor, u_now, "pca-u", uint64_t(k) * mp);
      result.eigenvectors.resize(uint64_t(k) * m);
      for (uint32_t i = 0; i < k; ++i)
        std::copy_n(vectors.data() + uint64_t(i) * mp, m, result.eigenvectors.data() + uint64_t(i) * m);
      result.eigenvalues.assign(theta.begin(), theta.begin() + k);
      result.boundary_gap = pca_boundary_gap(theta, k);
      result.iterations = it;
      result.converged = converged;
      result.stop = converged ? PcaStop::Converged : PcaStop::MaxIterations;
      log.small_ms = ms_since(small_start);
      result.history.push_back(log);
      break;
    }

    // 3f. Next block: Q = orthonormalise(CU), replacements from stream it.
    orthonormalise(SGB_PCA_MODE_NEXT, it);
    nonzero_prev = nonzero;
    log.small_ms = ms_since(small_start);
    result.history.push_back(log);
  }
  finish_pca_result(result);
  result.total_ms = ms_since(start);
  if (settings.memory) *settings.memory = rt.allocator.stats();
  return result;
}

void device_project_rows(vk::Context& context, const PcaResult& pca, const RowSource& source, const CoefficientFn& f,
                         uint32_t components, const DevicePcaSettings& settings) {
  if (components == 0) components = pca.components;
  if (source.columns() != pca.columns || components > pca.components || source.rows() == 0)
    throw InputError(fmt::format("device_project_rows: {} has {} rows and {} columns, the PCA {} columns; {} components "
                                 "asked for, the PCA has {} (expected rows, equal columns, at most {} components)",
                                 source.name(), source.rows(), source.columns(), pca.columns, components,
                                 pca.components, pca.components));
  check_float64(context);
  const Batching p = plan_batches(context, source, components, settings);
  const uint32_t m = pca.columns, mp = p.columns_pad, bp = p.block_pad;
  DeviceRuntime rt(context);
  GraphExecutor& executor = rt.executor;
  // c_r = E (x_r - mean): the scores kernel of step 3a with the eigenvectors as the block.
  DeviceArray mean(context, rt.allocator, "pca-mean", uint64_t(mp) * sizeof(double));
  DeviceArray e(context, rt.allocator, "pca-eigenvectors", uint64_t(bp) * mp * sizeof(double));
  std::vector<double> padded(uint64_t(bp) * mp, 0.0);
  std::copy(pca.mean.begin(), pca.mean.end(), padded.begin());
  upload<double>(executor, mean, "pca-mean", std::span<const double>(padded).first(mp));
  std::fill(padded.begin(), padded.end(), 0.0);
  for (uint32_t i = 0; i < components; ++i)
    std::copy_n(pca.eigenvectors.begin() + uint64_t(i) * m, m, padded.begin() + uint64_t(i) * mp);
  upload<double>(executor, e, "pca-eigenvectors", padded);
  Staging staging(context, rt.allocator, "pca-x-staging", p.batch_rows * mp * sizeof(float));
  std::vector<double> coefficients;
  stream_rows(source, p, staging, [&](uint64_t first, uint64_t rows, bool) {
    Graph g;
    const BufferHandle x = passes::add_upload_pass(g, "upload-pca-x", staging.import(g), "pca-x");
    const gpu::PcaParams params{uint32_t(rows), mp, bp, 0u, 0.0, 0.0};
    const BufferHandle z = add_pca_project_pass(g, x, mean.import(g), e.import(g), params, uint32_t(p.batch_rows));
    const BufferHandle back = passes::add_buffer_readback_pass(g, "readback-pca-z", z);
    executor.execute(g);
    const double* zd = static_cast<const double*>(executor.mapped(g, back));
    coefficients.resize(rows * components);
    for (uint64_t row = 0; row < rows; ++row)
      for (uint32_t c = 0; c < components; ++c) coefficients[row * components + c] = zd[row * bp + c];
    f(first, rows, coefficients);
  });
  if (settings.memory) *settings.memory = rt.allocator.stats();
}

std::vector<double> device_project_rows(vk::Context& context, const PcaResult& pca, const RowSource& source,
                                        uint32_t components, const DevicePcaSettings& settings) {
  if (components == 0) components = pca.components;
  std::vector<double> all(source.rows() * components);
  device_project_rows(
      context, pca, source,
      [&](uint64_t first, uint64_t count, std::span<const double> c) {
        std::copy(c.begin(), c.begin() + count * components, all.begin() + first * components);
      },
      components, settings);
  return all;
}

DevicePcaProduct::DevicePcaProduct(vk::Context& context)
    : context_(context), allocator_(context), pipelines_(context), executor_(context, allocator_, pipelines_) {}

DevicePcaProduct::~DevicePcaProduct() = default;

DevicePcaProduct::Result DevicePcaProduct::run(std::span<const float> x, std::span<const float> mean,
                                               std::span<const float> q, uint32_t rows, uint32_t columns,
                                               uint32_t block) {
  if (x.size() != uint64_t(rows) * columns || mean.size() != columns || q.size() != uint64_t(block) * columns ||
      rows == 0 || columns == 0 || block == 0)
    throw Error(fmt::format("device PCA: sizes do not fit: x {} (rows {} x columns {}), mean {}, q {} (block {})",
                            x.size(), rows, columns, mean.size(), q.size(), block));
  // Padded with zeros to the kernels' multiples (shared/pca.h): columns to 4, the block to the chunk.
  const uint32_t pc = round_up(columns, 4), pb = round_up(block, SGB_PCA_CHUNK);
  const uint64_t range = context_.properties().limits.maxStorageBufferRange;
  if (uint64_t(rows) * pc * sizeof(float) > range || uint64_t(pb) * pc * sizeof(double) > range)
    throw Error(fmt::format("device PCA: the batch ({} x {} floats) or Y ({} x {} doubles) is over "
                            "maxStorageBufferRange ({} bytes); use fewer rows or columns",
                            rows, pc, pb, pc, range));
  std::vector<double> mp(pc, 0.0), qp(uint64_t(pb) * pc, 0.0);
  std::copy(mean.begin(), mean.end(), mp.begin());
  for (uint32_t v = 0; v < block; ++v) std::copy_n(q.data() + uint64_t(v) * columns, columns, qp.data() + uint64_t(v) * pc);
  DeviceArray mean_d(context_, allocator_, "pca-mean", uint64_t(pc) * sizeof(double));
  DeviceArray q_d(context_, allocator_, "pca-q", uint64_t(pb) * pc * sizeof(double));
  DeviceArray y(context_, allocator_, "pca-y", uint64_t(pb) * pc * sizeof(double));
  DeviceArray variance(context_, allocator_, "pca-variance", uint64_t(pc) * sizeof(double));
  upload<double>(executor_, mean_d, "pca-mean", mp);
  upload<double>(executor_, q_d, "pca-q", qp);
  Staging staging(context_, allocator_, "pca-x-staging", uint64_t(rows) * pc * sizeof(float));
  for (uint32_t r = 0; r < rows; ++r)
    std::copy_n(x.data() + uint64_t(r) * columns, columns, staging.data<float>() + uint64_t(r) * pc);

  Graph g;
  const BufferHandle xb = passes::add_upload_pass(g, "upload-pca-x", staging.import(g), "pca-x");
  const BufferHandle mf = mean_d.import(g);
  const gpu::PcaParams params{rows, pc, pb, SGB_PCA_FLAG_FIRST_BATCH, 1.0 / rows, 0.0};
  const BufferHandle z = add_pca_project_pass(g, xb, mf, q_d.import(g), params, rows);
  const PcaAccumulateOutputs out = add_pca_accumulate_pass(g, xb, mf, z, y.import(g), variance.import(g), params);
  g.export_resource(out.variance, Access::StorageRead);
  const BufferHandle z_back = passes::add_buffer_readback_pass(g, "readback-z", z);
  const BufferHandle y_back = passes::add_buffer_readback_pass(g, "readback-y", out.y);
  const ExecutionReport report = executor_.execute(g);
  Result r;
  for (const PassTiming& t : report.passes) {
    if (t.name == "pca-project") r.project_ms = t.gpu_ms;
    if (t.name == "pca-accumulate") r.accumulate_ms = t.gpu_ms;
  }
  r.z.resize(uint64_t(rows) * block);
  r.y.resize(uint64_t(block) * columns);
  const double* zd = static_cast<const double*>(executor_.mapped(g, z_back));
  const double* yd = static_cast<const double*>(executor_.mapped(g, y_back));
  for (uint32_t row = 0; row < rows; ++row) std::copy_n(zd + uint64_t(row) * pb, block, r.z.data() + uint64_t(row) * block);
  for (uint32_t v = 0; v < block; ++v) std::copy_n(yd + uint64_t(v) * pc, columns, r.y.data() + uint64_t(v) * columns);
  return r;
}

}  // namespace sgb::bake
