#pragma once
// The renderer's scene: static geometry flattened into world space (every mesh primitive of every
// node instance, with the node hierarchy's transforms applied), its materials, and the camera the
// glTF file names. Vertices are per scene, not per mesh: the bake (METHOD.md) works on them.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <glm/glm.hpp>

#include "scene/camera.h"
#include "scene/camera_animation.h"

namespace sgb {

// glTF metallic-roughness factors. Textures are not used yet (a material that names one loads
// with a warning naming the material and the texture slot).
struct Material {
  std::string name;
  glm::vec3 base_color{0.8f};  // baseColorFactor.rgb (alpha is ignored)
  float metallic = 1.0f;       // glTF defaults
  float roughness = 1.0f;
  glm::vec3 emission{0.0f};    // emissiveFactor * KHR_materials_emissive_strength.emissiveStrength
  float specular = 1.0f;       // KHR_materials_specular.specularFactor: scales the dielectric Fresnel
                               // (0 makes a pure Lambert surface); specularColorFactor is not used
};

// One primitive of one node instance: a contiguous range of the scene's vertices and triangles.
struct MeshRange {
  std::string name;  // "<mesh name or mesh index>/<primitive index>" (node name in front when set)
  uint32_t first_vertex = 0;
  uint32_t vertex_count = 0;
  uint32_t first_triangle = 0;
  uint32_t triangle_count = 0;
  uint32_t material = 0;
};

struct Scene {
  std::string source;                  // the file it was loaded from
  std::vector<glm::vec3> positions;    // world space
  std::vector<glm::vec3> normals;      // world space, unit length, one per position
  std::vector<glm::uvec3> triangles;   // indices into positions, counter-clockwise = front
  std::vector<uint32_t> triangle_materials;  // one per triangle, index into materials
  std::vector<Material> materials;     // never empty: a default material is added when needed
  std::vector<MeshRange> meshes;
  std::optional<Camera> camera;        // the first perspective camera node in the scene, if any
  std::optional<CameraAnimation> camera_animation;  // that node's animation, when the file has one
  uint32_t dropped_degenerate_triangles = 0;  // zero-area triangles removed (a warning says so)

  glm::vec3 bounds_min{0.0f}, bounds_max{0.0f};  // of positions
};

// Caps applied before anything is allocated; exceeding one is an InputError naming the cap.
struct GltfLimits {
  uint64_t max_file_bytes = uint64_t(512) << 20;  // the .gltf/.glb and each external buffer
  uint32_t max_json_depth = 64;                   // nesting of JSON arrays and objects
  uint64_t max_vertices = uint64_t(1) << 24;      // scene total, after instancing
  uint64_t max_triangles = uint64_t(1) << 24;     // ids stay exact in float32 AOVs
  uint32_t max_node_depth = 64;                   // node hierarchy depth (also catches cycles)
};

// Loads a glTF 2.0 file (.gltf with external or data-URI buffers, or .glb). Everything tinygltf
// accepts is validated again before use, with checked 64-bit arithmetic (see gltf_loader.cpp).
// Throws sgb::InputError naming the file, the object (node, mesh, primitive, accessor,
// bufferView, buffer) and what was wrong. Warnings (textures ignored, degenerate triangles dropped,
// missing normals computed, non-triangle primitives skipped) go through log_warning.
Scene load_gltf(const std::string& path, const GltfLimits& limits = {});

}  // namespace sgb
