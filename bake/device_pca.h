#pragma once
// The PCA on the device (issue 5, item 4): bake/pca.h's block power iteration, steps 1-4 in the same
// order, with the same start and replacement vectors (pca_start_value, computed in the shader), sign
// convention and result fields, as compute passes (layouts and kernels: shaders/shared/pca.h).
//
// The rows are streamed: every pass visits the source batch by batch and uploads each batch into one
// device buffer of at most DevicePcaSettings::max_batch_bytes (and never more than the device's
// maxStorageBufferRange), so the matrix is never on the device. Per iteration the device keeps the
// block Q, Y = sum Z^T Xc, the Ritz vectors of this and the previous iteration and a small state; the
// host reads back a few numbers per iteration (nonzero count, eigenvalue change, sin^2 of the angle,
// the Ritz values) and decides whether to stop, as the host PCA does. Everything but the rows (float,
// as the source gives them) is float64, products included, so the iteration follows the host's step
// by step (1e-13 apart on 39,000 x 1,024 synthetic rows after 29 passes) and the tolerances, made for
// float64, keep their meaning; float products would leave a noise floor near 1e-7 of the largest
// eigenvalue. The result does not depend on the batch size beyond rounding.
//
// Needs shaderFloat64 (lavapipe has it); throws sgb::Error naming the device otherwise.
#include <span>
#include <vector>

#include "bake/pca.h"
#include "graph/graph_executor.h"
#include "shared/pca.h"
#include "vk/context.h"

namespace sgb::bake {

struct DevicePcaSettings {
  // Bytes of the device buffer that holds one batch of rows (clamped to maxStorageBufferRange). One
  // row (columns rounded up to 4 floats) over it is an sgb::Error.
  uint64_t max_batch_bytes = uint64_t(64) << 20;
  // When set, receives the device memory the call's allocator held at most (for benchmarks).
  vk::MemoryStats* memory = nullptr;
};

// Steps 1-3 on the device. Throws what pca_power_iteration() throws for bad options or data, an
// sgb::InputError if the block (components + oversampling) exceeds SGB_PCA_MAX_BLOCK, and
// sgb::Error if a row does not fit the batch budget or the device lacks what it needs.
PcaResult device_pca_power_iteration(vk::Context& context, const RowSource& source, const PcaOptions& options,
                                     const DevicePcaSettings& settings = {});

// Step 4 on the device: c_r = E (x_r - mean) for the first `components` eigenvectors (0: all k), per
// device batch as row_count x components doubles, as project_rows().
void device_project_rows(vk::Context& context, const PcaResult& pca, const RowSource& source, const CoefficientFn& f,
                         uint32_t components = 0, const DevicePcaSettings& settings = {});
std::vector<double> device_project_rows(vk::Context& context, const PcaResult& pca, const RowSource& source,
                                        uint32_t components = 0, const DevicePcaSettings& settings = {});

// The data pass's kernels as graph passes (shaders/shared/pca.h; params.columns and params.block padded).
// "pca-project": returns "pca-z" (z_rows x block doubles; z_rows >= params.rows, a fixed size so that
// the executor reuses the buffer across batches).
graph::BufferHandle add_pca_project_pass(graph::Graph& graph, graph::BufferHandle x, graph::BufferHandle mean,
                                         graph::BufferHandle q, const gpu::PcaParams& params, uint32_t z_rows);
// "pca-accumulate": y (block x columns, float64) += or = Z^T (X - mean); variance (columns, float64)
// too with SGB_PCA_FLAG_VARIANCE. Returns the next versions of y and variance.
struct PcaAccumulateOutputs {
  graph::BufferHandle y, variance;
};
PcaAccumulateOutputs add_pca_accumulate_pass(graph::Graph& graph, graph::BufferHandle x, graph::BufferHandle mean,
                                             graph::BufferHandle z, graph::BufferHandle y,
                                             graph::BufferHandle variance, const gpu::PcaParams& params);

// The two data-pass kernels on one batch of host data, for tests and benchmarks (bench_bake).
class DevicePcaProduct {
 public:
  explicit DevicePcaProduct(vk::Context& context);
  ~DevicePcaProduct();
  struct Result {
    std::vector<double> z;  // rows x block
    std::vector<double> y;  // block x columns
    double project_ms = 0.0, accumulate_ms = 0.0;
  };
  // x: rows x columns, mean: columns, q: block x columns. Throws sgb::Error for inconsistent sizes
  // or a buffer over maxStorageBufferRange.
  Result run(std::span<const float> x, std::span<const float> mean, std::span<const float> q, uint32_t rows,
             uint32_t columns, uint32_t block);

 private:
  vk::Context& context_;
  vk::Allocator allocator_;
  vk::PipelineCache pipelines_;
  graph::GraphExecutor executor_;
};

}  // namespace sgb::bake
