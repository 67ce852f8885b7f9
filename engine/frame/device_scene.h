#pragma once
// A Scene on the device: its BVH (as uniform texel buffers, shared/bvh.h) and the per-vertex,
// per-triangle and per-material data the shading passes read (shared/gbuffer.h). Uploaded once;
// import() adds the buffers to a frame's graph.
#include <memory>

#include "graph/graph_executor.h"
#include "passes/persistent_buffer.h"
#include "scene/bvh.h"
#include "scene/scene.h"

namespace sgb {

struct DeviceSceneHandles {
  graph::BufferHandle bvh_nodes, bvh_triangles, vertices, triangles, materials;
  VkBufferView bvh_node_view = VK_NULL_HANDLE;
  VkBufferView bvh_triangle_view = VK_NULL_HANDLE;
  uint32_t triangle_count = 0;
};

class DeviceScene {
 public:
  DeviceScene(graph::GraphExecutor& executor, const Scene& scene, const Bvh& bvh);
  DeviceSceneHandles import(graph::Graph& graph) const;
  uint32_t triangle_count() const { return triangle_count_; }

 private:
  std::unique_ptr<passes::PersistentBuffer> bvh_nodes_, bvh_triangles_, vertices_, triangles_, materials_;
  uint32_t triangle_count_ = 0;
};

}  // namespace sgb
