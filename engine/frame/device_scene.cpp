#include "frame/device_scene.h"

#include "shared/gbuffer.h"

namespace sgb {

using namespace graph;

DeviceBvh::DeviceBvh(GraphExecutor& executor, const Bvh& bvh) {
  const std::vector<uint32_t> node_texels = bvh_node_texels(bvh);
  nodes_ = passes::PersistentBuffer::upload(executor, "bvh-nodes", node_texels.data(), node_texels.size() * 4,
                                            VK_FORMAT_R32G32B32A32_UINT);
  triangles_ = passes::PersistentBuffer::upload(executor, "bvh-triangles", bvh.triangles.data(),
                                                bvh.triangles.size() * sizeof(gpu::BvhTriangle),
                                                VK_FORMAT_R32G32B32A32_SFLOAT);
}

passes::BvhBuffers DeviceBvh::import(Graph& g) const {
  return passes::BvhBuffers{nodes_->import(g), triangles_->import(g), nodes_->texel_view(), triangles_->texel_view()};
}

DeviceScene::DeviceScene(GraphExecutor& executor, const Scene& scene, const Bvh& bvh)
    : bvh_(executor, bvh), triangle_count_(uint32_t(scene.triangles.size())) {
  std::vector<gpu::SceneVertex> vertices(scene.positions.size());
  for (size_t i = 0; i < vertices.size(); ++i)
    vertices[i] = {glm::vec4(scene.positions[i], 1.0f), glm::vec4(scene.normals[i], 0.0f)};
  std::vector<gpu::SceneTriangle> triangles(scene.triangles.size());
  for (size_t i = 0; i < triangles.size(); ++i) triangles[i] = {glm::uvec4(scene.triangles[i], scene.triangle_materials[i])};
  std::vector<gpu::SceneMaterial> materials(scene.materials.size());
  for (size_t i = 0; i < materials.size(); ++i) {
    const Material& m = scene.materials[i];
    materials[i] = {glm::vec4(m.base_color, m.roughness), glm::vec4(m.emission, m.metallic)};
  }
  vertices_ = passes::PersistentBuffer::upload(executor, "scene-vertices", vertices.data(), vertices.size() * sizeof(vertices[0]),
                                               VK_FORMAT_R32G32B32A32_SFLOAT);
  triangles_ = passes::PersistentBuffer::upload(executor, "scene-triangles", triangles.data(),
                                                triangles.size() * sizeof(triangles[0]), VK_FORMAT_R32G32B32A32_UINT);
  materials_ = passes::PersistentBuffer::upload(executor, "scene-materials", materials.data(),
                                                materials.size() * sizeof(materials[0]), VK_FORMAT_R32G32B32A32_SFLOAT);
}

passes::SceneBuffers DeviceScene::import(Graph& g) const {
  passes::SceneBuffers h;
  h.bvh = bvh_.import(g);
  h.vertices = vertices_->import(g);
  h.triangles = triangles_->import(g);
  h.materials = materials_->import(g);
  h.vertex_texels = vertices_->texel_view();
  h.triangle_texels = triangles_->texel_view();
  h.material_texels = materials_->texel_view();
  h.triangle_count = triangle_count_;
  return h;
}

}  // namespace sgb
