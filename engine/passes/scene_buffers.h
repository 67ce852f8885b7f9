#pragma once
// The scene's device buffers as a frame's graph sees them (imported by frame/device_scene.h):
// what the passes that trace rays or shade surfaces take as inputs.
#include <vulkan/vulkan.h>

#include <cstdint>

#include "graph/render_graph.h"

namespace sgb::passes {

struct BvhBuffers {
  graph::BufferHandle nodes;      // gpu::BvhHeader, then gpu::BvhNode[] (shared/bvh.h)
  graph::BufferHandle triangles;  // gpu::BvhTriangle[]
  VkBufferView node_texels = VK_NULL_HANDLE;      // RGBA32UI uniform texel buffer view of `nodes`
  VkBufferView triangle_texels = VK_NULL_HANDLE;  // RGBA32F uniform texel buffer view of `triangles`
};

struct SceneBuffers {
  BvhBuffers bvh;
  graph::BufferHandle vertices, triangles, materials;  // gpu::SceneVertex, SceneTriangle, SceneMaterial
  // Uniform texel buffer views of the same buffers (lib/scene_texels.glsl reads them): on lavapipe
  // a storage-buffer load whose address differs between lanes is a loop of scalar loads, a texel
  // fetch one vector gather.
  VkBufferView vertex_texels = VK_NULL_HANDLE;    // RGBA32F: texel 2i position, 2i + 1 normal
  VkBufferView triangle_texels = VK_NULL_HANDLE;  // RGBA32UI: indices, material
  VkBufferView material_texels = VK_NULL_HANDLE;  // RGBA32F: texel 2i base colour + roughness, 2i + 1 emission + metallic
  uint32_t triangle_count = 0;
};

}  // namespace sgb::passes
