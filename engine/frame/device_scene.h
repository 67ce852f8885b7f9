#pragma once
// A Scene on the device: its BVH (as uniform texel buffers, shared/bvh.h) and the per-vertex,
// per-triangle and per-material data the shading passes read (shared/gbuffer.h). Uploaded once;
// import() adds the buffers to a frame's graph.
#include <memory>

#include "graph/graph_executor.h"
#include "passes/persistent_buffer.h"
#include "passes/scene_buffers.h"
#include "scene/bvh.h"
#include "scene/scene.h"

namespace sgb {

// The BVH alone: node and triangle texel buffers (what every pass that traces rays binds). A BVH
// built with triangle_pairs has leaves of pairs, which only bake-maps traces (it reads its own pair
// table and this buffer's nodes); the other passes' traversals would misread its leaves.
class DeviceBvh {
 public:
  DeviceBvh(graph::GraphExecutor& executor, const Bvh& bvh);
  passes::BvhBuffers import(graph::Graph& graph) const;

 private:
  std::unique_ptr<passes::PersistentBuffer> nodes_, triangles_;
};

class DeviceScene {
 public:
  DeviceScene(graph::GraphExecutor& executor, const Scene& scene, const Bvh& bvh);
  passes::SceneBuffers import(graph::Graph& graph) const;
  uint32_t triangle_count() const { return triangle_count_; }

 private:
  DeviceBvh bvh_;
  std::unique_ptr<passes::PersistentBuffer> vertices_, triangles_, materials_;
  uint32_t triangle_count_ = 0;
};

}  // namespace sgb
