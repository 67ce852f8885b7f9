#pragma once
// The PCA's data pass on the device (bake/pca.h step 3a), for one batch of rows: the two passes
// "pca-project" (Z = (X - mean) Q^T) and "pca-accumulate" (Y = Z^T (X - mean)), layouts in
// shaders/shared/pca.h. The rest of the device PCA (the loop over batches and iterations, steps
// 3b-3f) is not written yet (NOTES.md, issue 5); DevicePcaProduct runs the two passes on host data
// so that tests and benchmarks can check them against the host PCA.
#include <span>
#include <vector>

#include "graph/graph_executor.h"
#include "shared/pca.h"
#include "vk/context.h"

namespace sgb::bake {

// Returns "pca-z" (rows x block floats).
graph::BufferHandle add_pca_project_pass(graph::Graph& graph, graph::BufferHandle x, graph::BufferHandle mean,
                                         graph::BufferHandle q, const gpu::PcaParams& params);
// Returns "pca-y" (block x columns floats).
graph::BufferHandle add_pca_accumulate_pass(graph::Graph& graph, graph::BufferHandle x, graph::BufferHandle mean,
                                            graph::BufferHandle z, const gpu::PcaParams& params);

class DevicePcaProduct {
 public:
  explicit DevicePcaProduct(vk::Context& context);
  struct Result {
    std::vector<float> z;  // rows x block
    std::vector<float> y;  // block x columns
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
