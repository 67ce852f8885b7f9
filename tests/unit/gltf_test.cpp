// The glTF loader: the shipped scenes load with the counts in their README, and small files built
// here (so every expected position, normal and count is known analytically) check transforms,
// winding, index types, computed normals, degenerate triangles, materials, the camera, the file
// sandbox and the caps. The malformed corpus is in gltf_corpus_test.cpp.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <glm/gtc/constants.hpp>
#include <nlohmann/json.hpp>
#include <numbers>
#include <string>
#include <vector>

#include "core/error.h"
#include "support/test_helpers.h"
#include "core/log.h"
#include "scene/scene.h"

namespace sgb {
namespace {

using test::thrown_message;
using test::WarningCapture;

namespace fs = std::filesystem;
using nlohmann::json;

std::string scene_file(const char* name) {
  const fs::path path = fs::path(SGB_SCENES_DIR) / name;
  EXPECT_TRUE(fs::exists(path)) << path << " is missing: the meshes belong in the repository's scenes/";
  return path.string();
}

fs::path test_dir() { return test::fresh_test_dir("gltf_test"); }


// Builds small glTF files: one binary buffer that bufferViews are appended to, and the JSON.
class GltfBuilder {
 public:
  GltfBuilder() { doc_ = {{"asset", {{"version", "2.0"}}}}; }
  json& doc() { return doc_; }

  int add_view(const void* data, size_t size, size_t stride = 0) {
    while (bin_.size() % 4) bin_.push_back(0);
    json view = {{"buffer", 0}, {"byteOffset", bin_.size()}, {"byteLength", size}};
    if (stride) view["byteStride"] = stride;
    const auto* bytes = static_cast<const unsigned char*>(data);
    bin_.insert(bin_.end(), bytes, bytes + size);
    return append("bufferViews", view);
  }
  int add_vec3(const std::vector<glm::vec3>& v) {
    const int view = add_view(v.data(), v.size() * sizeof(glm::vec3));
    return append("accessors", {{"bufferView", view}, {"componentType", 5126}, {"count", v.size()}, {"type", "VEC3"}});
  }
  // component_type: 5121 (u8), 5123 (u16) or 5125 (u32)
  int add_indices(const std::vector<uint32_t>& indices, int component_type) {
    std::vector<unsigned char> bytes;
    for (uint32_t i : indices) {
      const size_t n = component_type == 5121 ? 1 : component_type == 5123 ? 2 : 4;
      for (size_t b = 0; b < n; ++b) bytes.push_back((unsigned char)(i >> (8 * b)));
    }
    const int view = add_view(bytes.data(), bytes.size());
    return append("accessors", {{"bufferView", view}, {"componentType", component_type}, {"count", indices.size()}, {"type", "SCALAR"}});
  }
  static json primitive(int position, int normal = -1, int indices = -1, int material = -1) {
    json p = {{"attributes", {{"POSITION", position}}}};
    if (normal >= 0) p["attributes"]["NORMAL"] = normal;
    if (indices >= 0) p["indices"] = indices;
    if (material >= 0) p["material"] = material;
    return p;
  }
  int add_mesh(const json& primitives, const std::string& name = "") {
    json mesh = {{"primitives", primitives}};
    if (!name.empty()) mesh["name"] = name;
    return append("meshes", mesh);
  }
  int add_node(const json& node) { return append("nodes", node); }
  int add_material(const json& material) { return append("materials", material); }
  void set_scene(const std::vector<int>& roots) {
    doc_["scenes"] = json::array({{{"nodes", roots}}});
    doc_["scene"] = 0;
  }

  std::string write_gltf(const fs::path& path) {
    json doc = doc_;
    doc["buffers"] = json::array({{{"byteLength", bin_.size()}, {"uri", "data:application/octet-stream;base64," + test::base64(bin_)}}});
    std::ofstream(path) << doc.dump(1);
    return path.string();
  }
  // The buffer as a separate file, `bin_uri` relative to the .gltf's folder.
  std::string write_gltf_external(const fs::path& path, const std::string& bin_uri) {
    json doc = doc_;
    doc["buffers"] = json::array({{{"byteLength", bin_.size()}, {"uri", bin_uri}}});
    fs::create_directories((path.parent_path() / bin_uri).parent_path());
    std::ofstream(path.parent_path() / bin_uri, std::ios::binary).write(reinterpret_cast<const char*>(bin_.data()), std::streamsize(bin_.size()));
    std::ofstream(path) << doc.dump(1);
    return path.string();
  }
  std::string write_glb(const fs::path& path) {
    json doc = doc_;
    doc["buffers"] = json::array({{{"byteLength", bin_.size()}}});
    std::string text = doc.dump();
    while (text.size() % 4) text += ' ';
    std::vector<unsigned char> bin = bin_;
    while (bin.size() % 4) bin.push_back(0);
    std::vector<unsigned char> out;
    const auto u32 = [&](uint32_t v) {
      for (int b = 0; b < 4; ++b) out.push_back((unsigned char)(v >> (8 * b)));
    };
    u32(0x46546C67), u32(2), u32(uint32_t(12 + 8 + text.size() + 8 + bin.size()));
    u32(uint32_t(text.size())), u32(0x4E4F534A);
    out.insert(out.end(), text.begin(), text.end());
    u32(uint32_t(bin.size())), u32(0x004E4942);
    out.insert(out.end(), bin.begin(), bin.end());
    std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(out.data()), std::streamsize(out.size()));
    return path.string();
  }

 private:
  int append(const char* key, const json& item) {
    if (!doc_.contains(key)) doc_[key] = json::array();
    doc_[key].push_back(item);
    return int(doc_[key].size()) - 1;
  }
  json doc_;
  std::vector<unsigned char> bin_;
};

const std::vector<glm::vec3> kTriangle = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};  // CCW seen from +Z
const std::vector<glm::vec3> kUpZ = {{0, 0, 1}, {0, 0, 1}, {0, 0, 1}};

// A one-triangle mesh with normals +Z and u16 indices; returns the mesh index.
int add_triangle_mesh(GltfBuilder& b, const std::string& name = "tri") {
  const int pos = b.add_vec3(kTriangle), nrm = b.add_vec3(kUpZ), idx = b.add_indices({0, 1, 2}, 5123);
  return b.add_mesh(json::array({GltfBuilder::primitive(pos, nrm, idx)}), name);
}

glm::dvec3 face_normal(const Scene& s, size_t t) {
  const glm::uvec3 tri = s.triangles[t];
  return glm::cross(glm::dvec3(s.positions[tri.y] - s.positions[tri.x]), glm::dvec3(s.positions[tri.z] - s.positions[tri.x]));
}

// Invariants every loaded scene must satisfy, whatever the file.
void expect_consistent(const Scene& s) {
  ASSERT_EQ(s.normals.size(), s.positions.size());
  ASSERT_EQ(s.triangle_materials.size(), s.triangles.size());
  ASSERT_FALSE(s.materials.empty());
  for (const glm::vec3& n : s.normals) ASSERT_NEAR(glm::length(n), 1.0f, 1e-5f);
  uint64_t triangles = 0;
  for (const MeshRange& r : s.meshes) {
    ASSERT_LT(r.material, s.materials.size()) << r.name;
    for (uint32_t t = r.first_triangle; t < r.first_triangle + r.triangle_count; ++t) {
      ASSERT_EQ(s.triangle_materials[t], r.material) << r.name;
      for (int k = 0; k < 3; ++k) {
        ASSERT_GE(s.triangles[t][k], r.first_vertex) << r.name;
        ASSERT_LT(s.triangles[t][k], r.first_vertex + r.vertex_count) << r.name;
      }
    }
    triangles += r.triangle_count;
  }
  EXPECT_EQ(triangles, s.triangles.size());
  for (const glm::vec3& p : s.positions) {
    ASSERT_TRUE(glm::all(glm::lessThanEqual(s.bounds_min, p)) && glm::all(glm::lessThanEqual(p, s.bounds_max)));
  }
}

const MeshRange* find_range(const Scene& s, const std::string& part) {
  for (const MeshRange& r : s.meshes)
    if (r.name.find(part) != std::string::npos) return &r;
  return nullptr;
}

// --- the shipped scenes (counts from scenes/README.md) ------------------------------------------

TEST(GltfShipped, PaperSceneHasItsThreeMeshesMaterialsAndCamera) {
  WarningCapture capture;
  const Scene s = load_gltf(scene_file("paper_scene.glb"));
  EXPECT_TRUE(capture.warnings.empty()) << capture.all();
  expect_consistent(s);
  EXPECT_EQ(s.positions.size(), 39319u);
  EXPECT_EQ(s.triangles.size(), 78220u);
  EXPECT_EQ(s.dropped_degenerate_triangles, 0u);
  ASSERT_EQ(s.meshes.size(), 3u);
  const struct {
    const char* name;
    uint32_t vertices;
    glm::vec3 base_color;
  } expected[] = {{"dragon", 36912, {0.8f, 0.8f, 0.8f}}, {"floor", 1681, {0.1f, 0.6f, 0.1f}}, {"red_box", 726, {0.7f, 0.08f, 0.06f}}};
  for (const auto& e : expected) {
    const MeshRange* r = find_range(s, e.name);
    ASSERT_NE(r, nullptr) << e.name;
    EXPECT_EQ(r->vertex_count, e.vertices) << e.name;
    EXPECT_VEC3_NEAR(s.materials[r->material].base_color, e.base_color, 1e-6);
    EXPECT_EQ(s.materials[r->material].metallic, 0.0f);
    EXPECT_EQ(s.materials[r->material].roughness, 1.0f);
  }
  // The floor: a 41x41 grid at y = 0 with x, z in [-1.5, 1.5]; its normals point up.
  const MeshRange& floor = *find_range(s, "floor");
  for (uint32_t v = floor.first_vertex; v < floor.first_vertex + floor.vertex_count; ++v) {
    EXPECT_EQ(s.positions[v].y, 0.0f);
    EXPECT_GT(s.normals[v].y, 0.999f);
  }
  EXPECT_VEC3_NEAR(s.bounds_min, glm::vec3(-1.5f, 0.0f, -1.5f), 1e-5);
  EXPECT_NEAR(s.bounds_max.x, 1.5f, 1e-5f);
  ASSERT_TRUE(s.camera.has_value());
  EXPECT_VEC3_NEAR(s.camera->eye, glm::vec3(1.6f, 1.1f, 2.2f), 1e-5);
  EXPECT_NEAR(s.camera->yfov_deg, 40.0f, 1e-4f);
  // It looks at the dragon: close to the manifest's default target (0, 0.3, 0).
  const glm::vec3 forward = glm::normalize(s.camera->target - s.camera->eye);
  EXPECT_GT(glm::dot(forward, glm::normalize(glm::vec3(0.0f, 0.3f, 0.0f) - s.camera->eye)), 0.999f);
  EXPECT_NEAR(glm::length(s.camera->target - s.camera->eye), 1.0f, 1e-5f);
  EXPECT_GT(s.camera->up.y, 0.9f);
}

TEST(GltfShipped, CornellBoxHasItsEmissiveLight) {
  const Scene s = load_gltf(scene_file("cornell.glb"));
  expect_consistent(s);
  EXPECT_EQ(s.positions.size(), 3960u);
  EXPECT_EQ(s.triangles.size(), 7072u);
  const MeshRange* light = find_range(s, "light");
  ASSERT_NE(light, nullptr);
  EXPECT_VEC3_NEAR(s.materials[light->material].emission, glm::vec3(17.0f, 12.0f, 4.0f), 1e-4);
  int emissive = 0;
  for (const Material& m : s.materials) emissive += glm::length(m.emission) > 0.0f;
  EXPECT_EQ(emissive, 1);
  ASSERT_TRUE(s.camera.has_value());
  EXPECT_NEAR(s.camera->yfov_deg, 39.31f, 0.01f);
  EXPECT_VEC3_NEAR(glm::normalize(s.camera->target - s.camera->eye), glm::vec3(0, 0, 1), 1e-5);  // looking +z
}

TEST(GltfShipped, DragonAndBunnyHaveTheirCounts) {
  const Scene dragon = load_gltf(scene_file("dragon.glb"));
  expect_consistent(dragon);
  EXPECT_EQ(dragon.positions.size(), 36912u);
  EXPECT_EQ(dragon.triangles.size(), 73820u);
  EXPECT_FALSE(dragon.camera.has_value());
  const Scene bunny = load_gltf(scene_file("bunny_low.glb"));
  expect_consistent(bunny);
  EXPECT_EQ(bunny.positions.size(), 1839u);
  EXPECT_EQ(bunny.triangles.size(), 3674u);
  // The shipped normals are outward and CCW is front: each face agrees with its corners' normals.
  size_t agree = 0;
  for (size_t t = 0; t < bunny.triangles.size(); ++t) {
    const glm::dvec3 n = face_normal(bunny, t);
    agree += glm::dot(n, glm::dvec3(bunny.normals[bunny.triangles[t].x])) > 0.0;
  }
  EXPECT_GT(double(agree) / double(bunny.triangles.size()), 0.99);
}

// --- transforms ----------------------------------------------------------------------------------

TEST(GltfTransforms, TrsPlacesVerticesWhereExpected) {
  GltfBuilder b;
  const int mesh = add_triangle_mesh(b);
  const double h = std::sqrt(0.5);  // 90 degrees about +Z: x -> y, y -> -x
  b.set_scene({b.add_node({{"mesh", mesh}, {"translation", {1, 2, 3}}, {"rotation", {0, 0, h, h}}, {"scale", {2, 2, 2}}})});
  const Scene s = load_gltf(b.write_gltf(test_dir() / "trs.gltf"));
  expect_consistent(s);
  ASSERT_EQ(s.positions.size(), 3u);
  EXPECT_VEC3_NEAR(s.positions[0], glm::vec3(1, 2, 3), 1e-6);
  EXPECT_VEC3_NEAR(s.positions[1], glm::vec3(1, 4, 3), 1e-6);
  EXPECT_VEC3_NEAR(s.positions[2], glm::vec3(-1, 2, 3), 1e-6);
  for (const glm::vec3& n : s.normals) EXPECT_VEC3_NEAR(n, glm::vec3(0, 0, 1), 1e-6);
  EXPECT_VEC3_NEAR(s.bounds_min, glm::vec3(-1, 2, 3), 1e-6);
  EXPECT_VEC3_NEAR(s.bounds_max, glm::vec3(1, 4, 3), 1e-6);
}

TEST(GltfTransforms, MatrixGivesTheSameResultAsItsTrs) {
  GltfBuilder b;
  const int mesh = add_triangle_mesh(b);
  // T(1,2,3) * Rz(90) * S(2), column-major.
  b.set_scene({b.add_node({{"mesh", mesh}, {"matrix", {0, 2, 0, 0, -2, 0, 0, 0, 0, 0, 2, 0, 1, 2, 3, 1}}})});
  const Scene s = load_gltf(b.write_gltf(test_dir() / "matrix.gltf"));
  ASSERT_EQ(s.positions.size(), 3u);
  EXPECT_VEC3_NEAR(s.positions[0], glm::vec3(1, 2, 3), 1e-6);
  EXPECT_VEC3_NEAR(s.positions[1], glm::vec3(1, 4, 3), 1e-6);
  EXPECT_VEC3_NEAR(s.positions[2], glm::vec3(-1, 2, 3), 1e-6);
}

TEST(GltfTransforms, HierarchyComposesParentThenChild) {
  GltfBuilder b;
  const int mesh = add_triangle_mesh(b, "leaf");
  const int grandchild = b.add_node({{"name", "grandchild"}, {"mesh", mesh}, {"translation", {0, 0, 1}}});
  const int child = b.add_node({{"name", "child"}, {"mesh", mesh}, {"translation", {0, 1, 0}}, {"children", {grandchild}}});
  b.set_scene({b.add_node({{"name", "parent"}, {"translation", {10, 0, 0}}, {"scale", {2, 2, 2}}, {"children", {child}}})});
  const Scene s = load_gltf(b.write_gltf(test_dir() / "hierarchy.gltf"));
  expect_consistent(s);
  ASSERT_EQ(s.meshes.size(), 2u);
  EXPECT_EQ(s.meshes[0].name, "child/leaf/0");
  EXPECT_EQ(s.meshes[1].name, "grandchild/leaf/0");
  // child: p -> (10, 0, 0) + 2 (p + (0, 1, 0)); grandchild adds 2 (0, 0, 1).
  EXPECT_VEC3_NEAR(s.positions[0], glm::vec3(10, 2, 0), 1e-6);
  EXPECT_VEC3_NEAR(s.positions[1], glm::vec3(12, 2, 0), 1e-6);
  EXPECT_VEC3_NEAR(s.positions[2], glm::vec3(10, 4, 0), 1e-6);
  EXPECT_VEC3_NEAR(s.positions[3], glm::vec3(10, 2, 2), 1e-6);
  EXPECT_VEC3_NEAR(s.positions[5], glm::vec3(10, 4, 2), 1e-6);
  EXPECT_EQ(s.triangles[1], glm::uvec3(3, 4, 5));  // the second instance's indices are offset
}

TEST(GltfTransforms, MirrorsFlipWindingSoCounterClockwiseStaysFront) {
  for (const glm::vec3 scale : {glm::vec3(1, 1, 1), glm::vec3(-1, 1, 1), glm::vec3(1, 1, -1), glm::vec3(-1, -1, -1)}) {
    GltfBuilder b;
    const int mesh = add_triangle_mesh(b);
    b.set_scene({b.add_node({{"mesh", mesh}, {"scale", {scale.x, scale.y, scale.z}}})});
    const Scene s = load_gltf(b.write_gltf(test_dir() / "mirror.gltf"));
    ASSERT_EQ(s.triangles.size(), 1u);
    const glm::dvec3 geometric = glm::normalize(face_normal(s, 0));
    // The normal follows the mirror (inverse transpose); the winding must agree with it.
    const glm::vec3 expected_normal(0, 0, scale.z);
    for (const glm::vec3& n : s.normals) EXPECT_VEC3_NEAR(n, expected_normal, 1e-6);
    EXPECT_GT(glm::dot(geometric, glm::dvec3(s.normals[0])), 0.999) << "scale " << scale.x << " " << scale.y << " " << scale.z;
  }
}

TEST(GltfTransforms, NormalsUseTheInverseTransposeUnderNonUniformScale) {
  GltfBuilder b;
  const float r = 1.0f / std::sqrt(3.0f);
  const int pos = b.add_vec3({{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}), nrm = b.add_vec3({{r, r, r}, {r, r, r}, {r, r, r}});
  const int mesh = b.add_mesh(json::array({GltfBuilder::primitive(pos, nrm)}));
  b.set_scene({b.add_node({{"mesh", mesh}, {"scale", {2, 1, 1}}})});
  const Scene s = load_gltf(b.write_gltf(test_dir() / "nonuniform.gltf"));
  // World triangle (2,0,0), (0,1,0), (0,0,1) has normal (1, 2, 2) / 3; scaling the normal by 2 in x
  // (the naive transform) would give (2, 1, 1) / sqrt 6.
  const glm::dvec3 expected = glm::dvec3(1, 2, 2) / 3.0;
  for (const glm::vec3& n : s.normals) EXPECT_VEC3_NEAR(n, expected, 1e-6);
  EXPECT_VEC3_NEAR(glm::normalize(face_normal(s, 0)), expected, 1e-6);
}

// --- indices -------------------------------------------------------------------------------------

TEST(GltfIndices, ByteShortIntAndNoIndicesGiveTheSameQuad) {
  const std::vector<glm::vec3> quad = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  const std::vector<uint32_t> indices = {0, 1, 2, 0, 2, 3};
  std::vector<std::vector<glm::vec3>> corners;  // per file: the 6 triangle corners, in order
  for (int type : {5121, 5123, 5125, 0}) {
    GltfBuilder b;
    json prim;
    if (type) {
      prim = GltfBuilder::primitive(b.add_vec3(quad), -1, b.add_indices(indices, type));
    } else {
      std::vector<glm::vec3> flat;
      for (uint32_t i : indices) flat.push_back(quad[i]);
      prim = GltfBuilder::primitive(b.add_vec3(flat));
    }
    b.set_scene({b.add_node({{"mesh", b.add_mesh(json::array({prim}))}})});
    WarningCapture capture;  // no NORMAL: a warning, checked elsewhere
    const Scene s = load_gltf(b.write_gltf(test_dir() / ("indices_" + std::to_string(type) + ".gltf")));
    expect_consistent(s);
    ASSERT_EQ(s.triangles.size(), 2u) << "componentType " << type;
    EXPECT_EQ(s.positions.size(), type ? 4u : 6u);
    std::vector<glm::vec3> c;
    for (const glm::uvec3& t : s.triangles)
      for (int k = 0; k < 3; ++k) c.push_back(s.positions[t[k]]);
    corners.push_back(c);
    for (const glm::vec3& n : s.normals) EXPECT_VEC3_NEAR(n, glm::vec3(0, 0, 1), 1e-6);
  }
  for (size_t f = 1; f < corners.size(); ++f) EXPECT_EQ(corners[f], corners[0]) << "file " << f;
}

TEST(GltfIndices, StridedIndicesAndPositionsAreRead) {
  // Positions interleaved with padding (stride 16) and u16 indices with stride 4.
  GltfBuilder b;
  const float interleaved[] = {0, 0, 0, -7, 1, 0, 0, -7, 0, 1, 0, -7};
  const int pos_view = b.add_view(interleaved, sizeof interleaved, 16);
  const int pos = 0;
  b.doc()["accessors"] = json::array({{{"bufferView", pos_view}, {"componentType", 5126}, {"count", 3}, {"type", "VEC3"}}});
  const uint16_t strided_indices[] = {0, 9, 1, 9, 2, 9};
  const int idx_view = b.add_view(strided_indices, sizeof strided_indices, 4);
  b.doc()["accessors"].push_back({{"bufferView", idx_view}, {"componentType", 5123}, {"count", 3}, {"type", "SCALAR"}});
  b.set_scene({b.add_node({{"mesh", b.add_mesh(json::array({GltfBuilder::primitive(pos, -1, 1)}))}})});
  WarningCapture capture;
  const Scene s = load_gltf(b.write_gltf(test_dir() / "strided.gltf"));
  ASSERT_EQ(s.positions.size(), 3u);
  EXPECT_VEC3_NEAR(s.positions[1], glm::vec3(1, 0, 0), 0.0);
  EXPECT_VEC3_NEAR(s.positions[2], glm::vec3(0, 1, 0), 0.0);
  EXPECT_EQ(s.triangles[0], glm::uvec3(0, 1, 2));
}

// --- computed normals ----------------------------------------------------------------------------

TEST(GltfNormals, MissingNormalsOfAFlatGridAreItsPlaneNormalWithAWarning) {
  GltfBuilder b;
  std::vector<glm::vec3> grid;
  std::vector<uint32_t> indices;
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 3; ++x) grid.emplace_back(x, y, 0);
  for (uint32_t y = 0; y < 2; ++y)
    for (uint32_t x = 0; x < 2; ++x) {
      const uint32_t i = y * 3 + x;
      indices.insert(indices.end(), {i, i + 1, i + 4, i, i + 4, i + 3});
    }
  const int mesh = b.add_mesh(json::array({GltfBuilder::primitive(b.add_vec3(grid), -1, b.add_indices(indices, 5125))}), "grid");
  // Rotated 90 degrees about +X: the plane's normal +Z becomes -Y.
  const double h = std::sqrt(0.5);
  b.set_scene({b.add_node({{"mesh", mesh}, {"rotation", {h, 0, 0, h}}})});
  WarningCapture capture;
  const Scene s = load_gltf(b.write_gltf(test_dir() / "grid.gltf"));
  for (const glm::vec3& n : s.normals) EXPECT_VEC3_NEAR(n, glm::vec3(0, -1, 0), 1e-6);
  EXPECT_EQ(capture.count_containing("mesh 'grid' (0) primitive 0 has no NORMAL attribute; smooth area-weighted normals are computed"), 1u)
      << capture.all();
}

TEST(GltfNormals, ComputedNormalsAreAreaWeighted) {
  // Vertex 0 is shared by a big triangle facing +Z (cross product length 16) and a small one
  // facing +Y (length 1): area weighting gives (0, 1, 16) / sqrt 257; equal or angle weights
  // (both corners are right angles) would give (0, 1, 1) / sqrt 2.
  GltfBuilder b;
  const int pos = b.add_vec3({{0, 0, 0}, {4, 0, 0}, {0, 4, 0}, {0, 0, 1}, {1, 0, 0}});
  const int idx = b.add_indices({0, 1, 2, 0, 3, 4}, 5123);
  b.set_scene({b.add_node({{"mesh", b.add_mesh(json::array({GltfBuilder::primitive(pos, -1, idx)}))}})});
  WarningCapture capture;
  const Scene s = load_gltf(b.write_gltf(test_dir() / "weights.gltf"));
  EXPECT_VEC3_NEAR(s.normals[0], glm::dvec3(0, 1, 16) / std::sqrt(257.0), 1e-6);
  EXPECT_VEC3_NEAR(s.normals[1], glm::vec3(0, 0, 1), 1e-6);
  EXPECT_VEC3_NEAR(s.normals[3], glm::vec3(0, 1, 0), 1e-6);
}

TEST(GltfNormals, ComputedNormalsOfASphereAreRadial) {
  // A UV sphere with shared seam and pole vertices, CCW outward.
  constexpr int kRings = 24, kSegments = 48;
  std::vector<glm::vec3> positions = {{0, 1, 0}};
  for (int r = 1; r < kRings; ++r) {
    const double theta = std::numbers::pi * r / kRings;
    for (int k = 0; k < kSegments; ++k) {
      const double phi = 2 * std::numbers::pi * k / kSegments;
      positions.emplace_back(std::sin(theta) * std::cos(phi), std::cos(theta), -std::sin(theta) * std::sin(phi));
    }
  }
  positions.emplace_back(0, -1, 0);
  const auto ring = [&](int r, int k) { return uint32_t(1 + (r - 1) * kSegments + (k % kSegments)); };
  const uint32_t bottom = uint32_t(positions.size() - 1);
  std::vector<uint32_t> indices;
  for (int k = 0; k < kSegments; ++k) {
    indices.insert(indices.end(), {0, ring(1, k), ring(1, k + 1)});
    for (int r = 1; r < kRings - 1; ++r)
      indices.insert(indices.end(), {ring(r, k), ring(r + 1, k), ring(r + 1, k + 1), ring(r, k), ring(r + 1, k + 1), ring(r, k + 1)});
    indices.insert(indices.end(), {ring(kRings - 1, k), bottom, ring(kRings - 1, k + 1)});
  }
  GltfBuilder b;
  const int mesh = b.add_mesh(json::array({GltfBuilder::primitive(b.add_vec3(positions), -1, b.add_indices(indices, 5125))}));
  b.set_scene({b.add_node({{"mesh", mesh}, {"translation", {5, 0, 0}}})});
  WarningCapture capture;
  const Scene s = load_gltf(b.write_gltf(test_dir() / "sphere.gltf"));
  expect_consistent(s);
  // Brute force: for each vertex, the sum of the cross products of every triangle that uses it.
  std::vector<glm::dvec3> reference(positions.size(), glm::dvec3(0.0));
  for (size_t i = 0; i < indices.size(); i += 3) {
    const glm::dvec3 p0(positions[indices[i]]), p1(positions[indices[i + 1]]), p2(positions[indices[i + 2]]);
    for (int k = 0; k < 3; ++k) reference[indices[i + size_t(k)]] += glm::cross(p1 - p0, p2 - p0);
  }
  double worst = 1.0;
  for (size_t v = 0; v < s.positions.size(); ++v) {
    EXPECT_VEC3_NEAR(s.normals[v], glm::normalize(reference[v]), 1e-5);
    // Area weighting on a UV sphere tilts the normals next to the poles a little (fan triangles
    // above, quads below): 1.3 degrees at this resolution, shrinking as it grows.
    const glm::dvec3 radial = glm::normalize(glm::dvec3(s.positions[v]) - glm::dvec3(5, 0, 0));
    worst = std::min(worst, glm::dot(radial, glm::dvec3(s.normals[v])));
  }
  for (size_t t = 0; t < s.triangles.size(); ++t)  // outward winding agrees with the computed normals
    ASSERT_GT(glm::dot(face_normal(s, t), glm::dvec3(s.normals[s.triangles[t].x])), 0.0) << "triangle " << t;
  EXPECT_GT(worst, std::cos(glm::radians(2.0))) << "worst angle " << glm::degrees(std::acos(worst)) << " degrees";
  EXPECT_VEC3_NEAR(s.normals[0], glm::vec3(0, 1, 0), 1e-6);
  EXPECT_VEC3_NEAR(s.normals[bottom], glm::vec3(0, -1, 0), 1e-6);
}

TEST(GltfNormals, ACubeWithSplitFacesGetsExactFaceNormals) {
  std::vector<glm::vec3> positions;
  std::vector<uint32_t> indices;
  std::vector<glm::vec3> face_normals;
  for (int axis = 0; axis < 3; ++axis) {
    for (float side : {-1.0f, 1.0f}) {
      glm::vec3 n(0), u(0), v(0);
      n[axis] = side;
      u[(axis + 1) % 3] = 1;
      v[(axis + 2) % 3] = 1;
      if (side < 0) std::swap(u, v);  // keep u x v = n: CCW seen from outside
      const uint32_t first = uint32_t(positions.size());
      for (const glm::vec2 c : {glm::vec2(-1, -1), glm::vec2(1, -1), glm::vec2(1, 1), glm::vec2(-1, 1)}) {
        positions.push_back(n + c.x * u + c.y * v);
        face_normals.push_back(n);
      }
      indices.insert(indices.end(), {first, first + 1, first + 2, first, first + 2, first + 3});
    }
  }
  GltfBuilder b;
  const int mesh = b.add_mesh(json::array({GltfBuilder::primitive(b.add_vec3(positions), -1, b.add_indices(indices, 5123))}));
  b.set_scene({b.add_node({{"mesh", mesh}})});
  WarningCapture capture;
  const Scene s = load_gltf(b.write_gltf(test_dir() / "cube.gltf"));
  ASSERT_EQ(s.normals.size(), 24u);
  for (size_t v = 0; v < 24; ++v) EXPECT_VEC3_NEAR(s.normals[v], face_normals[v], 1e-6);
}

// --- degenerate triangles ------------------------------------------------------------------------

TEST(GltfDegenerate, ZeroAreaAndRepeatedIndexTrianglesAreDroppedWithOneWarning) {
  GltfBuilder b;
  // Triangle 0 is fine, 1 repeats an index, 2 is collinear (vertex 3 lies on the edge's line).
  const int pos = b.add_vec3({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {2, 0, 0}});
  const int idx = b.add_indices({0, 1, 2, 0, 0, 1, 0, 1, 3}, 5123);
  const int mesh = b.add_mesh(json::array({GltfBuilder::primitive(pos, -1, idx)}), "sliver");
  // The second instance is squashed flat (scale y = 0): all three of its triangles have zero
  // area in world space, although triangle 0 is fine in the mesh.
  b.set_scene({b.add_node({{"mesh", mesh}}), b.add_node({{"mesh", mesh}, {"scale", {1, 0, 1}}})});
  WarningCapture capture;
  const Scene s = load_gltf(b.write_gltf(test_dir() / "degenerate.gltf"));
  expect_consistent(s);
  EXPECT_EQ(s.dropped_degenerate_triangles, 5u);
  ASSERT_EQ(s.triangles.size(), 1u);
  EXPECT_EQ(s.triangles[0], glm::uvec3(0, 1, 2));
  ASSERT_EQ(s.meshes.size(), 2u);
  EXPECT_EQ(s.meshes[0].triangle_count, 1u);
  EXPECT_EQ(s.meshes[1].triangle_count, 0u);
  EXPECT_EQ(s.meshes[1].vertex_count, 4u);  // vertices stay: ranges keep their accessor's layout
  EXPECT_EQ(capture.count_containing("degenerate triangles"), 1u) << capture.all();
  EXPECT_EQ(capture.count_containing("dropped 5 degenerate triangles"), 1u) << capture.all();
  EXPECT_EQ(capture.count_containing("mesh 'sliver' (0) primitive 0"), 2u) << capture.all();  // + the NORMAL warning
}

// --- materials -----------------------------------------------------------------------------------

TEST(GltfMaterials, TexturesLoadWithAWarningNamingMaterialAndSlot) {
  GltfBuilder b;
  const int pos = b.add_vec3(kTriangle);
  const int material = b.add_material({{"name", "brick"},
                                       {"pbrMetallicRoughness", {{"baseColorFactor", {0.5, 0.25, 0.125, 1}}, {"baseColorTexture", {{"index", 0}}}}},
                                       {"normalTexture", {{"index", 1}}}});
  b.doc()["textures"] = json::array({{{"source", 0}}, {{"source", 1}}});
  // Neither image is decoded: one is not even a PNG, the other is an external file.
  b.doc()["images"] = json::array({{{"uri", "data:image/png;base64,bm90IGEgcG5n"}}, {{"uri", "brick_normal.png"}}});
  b.set_scene({b.add_node({{"mesh", b.add_mesh(json::array({GltfBuilder::primitive(pos, -1, -1, material)}))}})});
  const fs::path dir = test_dir();
  std::ofstream(dir / "brick_normal.png") << "not a png either";
  WarningCapture capture;
  const Scene s = load_gltf(b.write_gltf(dir / "textured.gltf"));
  ASSERT_EQ(s.materials.size(), 1u);
  EXPECT_EQ(s.materials[0].name, "brick");
  EXPECT_VEC3_NEAR(s.materials[0].base_color, glm::vec3(0.5f, 0.25f, 0.125f), 0.0);
  EXPECT_EQ(capture.count_containing("material 'brick' (0) uses baseColorTexture (texture 0), normalTexture (texture 1)"), 1u) << capture.all();
}

TEST(GltfMaterials, PrimitivesWithoutMaterialShareOneDefault) {
  GltfBuilder b;
  const int pos = b.add_vec3(kTriangle), nrm = b.add_vec3(kUpZ);
  const int red = b.add_material({{"name", "red"}, {"pbrMetallicRoughness", {{"baseColorFactor", {1, 0, 0, 1}}, {"metallicFactor", 0.25}, {"roughnessFactor", 0.5}}}});
  const int mesh = b.add_mesh(json::array({GltfBuilder::primitive(pos, nrm), GltfBuilder::primitive(pos, nrm, -1, red), GltfBuilder::primitive(pos, nrm)}));
  b.set_scene({b.add_node({{"mesh", mesh}}), b.add_node({{"mesh", mesh}})});
  const Scene s = load_gltf(b.write_gltf(test_dir() / "default_material.gltf"));
  expect_consistent(s);
  ASSERT_EQ(s.materials.size(), 2u);
  EXPECT_EQ(s.materials[0].metallic, 0.25f);
  EXPECT_EQ(s.materials[0].roughness, 0.5f);
  EXPECT_EQ(s.materials[1].name, "default");
  ASSERT_EQ(s.meshes.size(), 6u);
  for (size_t i = 0; i < 6; ++i) EXPECT_EQ(s.meshes[i].material, i % 3 == 1 ? 0u : 1u) << s.meshes[i].name;
}

TEST(GltfMaterials, EmissionIsFactorTimesStrength) {
  GltfBuilder b;
  const int pos = b.add_vec3(kTriangle), nrm = b.add_vec3(kUpZ);
  const int lamp = b.add_material({{"name", "lamp"},
                                   {"emissiveFactor", {1, 0.5, 0.25}},
                                   {"extensions", {{"KHR_materials_emissive_strength", {{"emissiveStrength", 4}}}}}});
  b.doc()["extensionsUsed"] = {"KHR_materials_emissive_strength"};
  b.set_scene({b.add_node({{"mesh", b.add_mesh(json::array({GltfBuilder::primitive(pos, nrm, -1, lamp)}))}})});
  const Scene s = load_gltf(b.write_gltf(test_dir() / "emissive.gltf"));
  EXPECT_VEC3_NEAR(s.materials[0].emission, glm::vec3(4, 2, 1), 0.0);
}

TEST(GltfPrimitives, NonTrianglePrimitivesAreSkippedWithAWarning) {
  GltfBuilder b;
  const int pos = b.add_vec3(kTriangle), nrm = b.add_vec3(kUpZ);
  json lines = GltfBuilder::primitive(pos, nrm);
  lines["mode"] = 1;
  b.set_scene({b.add_node({{"mesh", b.add_mesh(json::array({lines, GltfBuilder::primitive(pos, nrm)}), "mixed")}})});
  WarningCapture capture;
  const Scene s = load_gltf(b.write_gltf(test_dir() / "lines.gltf"));
  ASSERT_EQ(s.meshes.size(), 1u);
  EXPECT_EQ(s.meshes[0].name, "mixed/1");
  EXPECT_EQ(capture.count_containing("mesh 'mixed' (0) primitive 0: mode 1 (LINES) is not supported"), 1u) << capture.all();
}

// --- camera and scenes ---------------------------------------------------------------------------

TEST(GltfCamera, FirstPerspectiveCameraNodeGivesEyeForwardUpAndFov) {
  GltfBuilder b;
  const int mesh = add_triangle_mesh(b);
  b.doc()["cameras"] = json::array({{{"type", "orthographic"}, {"orthographic", {{"xmag", 1}, {"ymag", 1}, {"znear", 0.1}, {"zfar", 10}}}},
                                    {{"type", "perspective"}, {"perspective", {{"yfov", 0.5}, {"znear", 0.1}}}},
                                    {{"type", "perspective"}, {"perspective", {{"yfov", 1.0}, {"znear", 0.1}}}}});
  const double h = std::sqrt(0.5);  // 90 degrees about +Y: -Z turns to -X
  const int ortho = b.add_node({{"camera", 0}});
  const int cam = b.add_node({{"name", "cam"}, {"camera", 1}, {"translation", {1, 0, 0}}, {"rotation", {0, h, 0, h}}});
  const int rig = b.add_node({{"translation", {0, 0, 5}}, {"children", {cam}}});
  const int later = b.add_node({{"camera", 2}});
  b.set_scene({b.add_node({{"mesh", mesh}}), ortho, rig, later});
  WarningCapture capture;
  const Scene s = load_gltf(b.write_gltf(test_dir() / "camera.gltf"));
  ASSERT_TRUE(s.camera.has_value());
  EXPECT_VEC3_NEAR(s.camera->eye, glm::vec3(1, 0, 5), 1e-6);
  EXPECT_VEC3_NEAR(s.camera->target, glm::vec3(0, 0, 5), 1e-6);
  EXPECT_VEC3_NEAR(s.camera->up, glm::vec3(0, 1, 0), 1e-6);
  EXPECT_NEAR(s.camera->yfov_deg, 0.5 * 180.0 / std::numbers::pi, 1e-4);
  EXPECT_EQ(capture.count_containing("orthographic"), 1u) << capture.all();
}

TEST(GltfScenes, TheDefaultSceneIsTheOneLoaded) {
  GltfBuilder b;
  const int mesh = add_triangle_mesh(b);
  const int a = b.add_node({{"mesh", mesh}, {"translation", {0, 0, -1}}});
  const int c = b.add_node({{"mesh", mesh}, {"translation", {0, 0, 7}}});
  b.doc()["scenes"] = json::array({{{"nodes", {a}}}, {{"nodes", {c}}}});
  b.doc()["scene"] = 1;
  const Scene s = load_gltf(b.write_gltf(test_dir() / "scenes.gltf"));
  ASSERT_EQ(s.positions.size(), 3u);
  EXPECT_EQ(s.positions[0].z, 7.0f);
  b.doc().erase("scene");  // no default: scene 0
  EXPECT_EQ(load_gltf(b.write_gltf(test_dir() / "scene0.gltf")).positions[0].z, -1.0f);
}

TEST(GltfScenes, WithoutScenesEveryRootNodeIsLoaded) {
  GltfBuilder b;
  const int mesh = add_triangle_mesh(b);
  const int child = b.add_node({{"mesh", mesh}, {"translation", {0, 0, 1}}});
  b.add_node({{"mesh", mesh}, {"children", {child}}});
  b.add_node({{"mesh", mesh}, {"translation", {0, 0, 2}}});
  const Scene s = load_gltf(b.write_gltf(test_dir() / "no_scenes.gltf"));
  ASSERT_EQ(s.meshes.size(), 3u);  // root 1, its child 0, root 2: each once
  EXPECT_EQ(s.positions[0].z, 0.0f);
  EXPECT_EQ(s.positions[3].z, 1.0f);
  EXPECT_EQ(s.positions[6].z, 2.0f);
}

TEST(GltfScenes, GlbAndExternalBuffersLoadLikeDataUris) {
  GltfBuilder b;
  const int mesh = add_triangle_mesh(b);
  b.set_scene({b.add_node({{"mesh", mesh}, {"translation", {1, 2, 3}}})});
  const fs::path dir = test_dir();
  const Scene embedded = load_gltf(b.write_gltf(dir / "embedded.gltf"));
  const Scene binary = load_gltf(b.write_glb(dir / "binary.glb"));
  const Scene external = load_gltf(b.write_gltf_external(dir / "external.gltf", "buffers/tri data.bin"));
  for (const Scene* s : {&binary, &external}) {
    EXPECT_EQ(s->positions, embedded.positions);
    EXPECT_EQ(s->normals, embedded.normals);
    EXPECT_EQ(s->triangles, embedded.triangles);
  }
  // A percent-encoded URI is decoded, and a symlink that stays inside the folder is fine.
  fs::create_symlink("tri data.bin", dir / "buffers" / "link.bin");
  json doc = json::parse(std::ifstream(dir / "external.gltf"));
  doc["buffers"][0]["uri"] = "buffers/link.bin";
  std::ofstream(dir / "linked.gltf") << doc.dump();
  EXPECT_EQ(load_gltf((dir / "linked.gltf").string()).positions, embedded.positions);
  doc["buffers"][0]["uri"] = "buffers/tri%20data.bin";
  std::ofstream(dir / "encoded.gltf") << doc.dump();
  EXPECT_EQ(load_gltf((dir / "encoded.gltf").string()).positions, embedded.positions);
}

// --- the sandbox and the caps --------------------------------------------------------------------

TEST(GltfSandbox, SymlinksOutOfTheFolderAreRefused) {
  GltfBuilder b;
  const int mesh = add_triangle_mesh(b);
  b.set_scene({b.add_node({{"mesh", mesh}})});
  const fs::path dir = test_dir();
  fs::create_directories(dir / "asset");
  const std::string path = b.write_gltf_external(dir / "asset" / "scene.gltf", "data.bin");
  fs::rename(dir / "asset" / "data.bin", dir / "outside.bin");
  fs::create_symlink("../outside.bin", dir / "asset" / "data.bin");
  const std::string message = thrown_message<InputError>([&] { load_gltf(path); });
  EXPECT_CONTAINS(message, "scene.gltf");
  EXPECT_CONTAINS(message, "external file 'data.bin' resolves to");
  EXPECT_CONTAINS(message, "outside the asset's folder");
}

TEST(GltfSandbox, MissingPathsAndFoldersAreInputErrors) {
  const fs::path dir = test_dir();
  EXPECT_CONTAINS(thrown_message<InputError>([&] { load_gltf((dir / "nothing.gltf").string()); }), "nothing.gltf: no such file");
  EXPECT_CONTAINS(thrown_message<InputError>([&] { load_gltf(dir.string()); }), "is a folder");
}

TEST(GltfLimitsTest, CapsApplyAtTheirBoundary) {
  GltfBuilder b;
  const int mesh = add_triangle_mesh(b);
  const int leaf = b.add_node({{"mesh", mesh}});
  const int middle = b.add_node({{"children", {leaf}}});
  b.set_scene({b.add_node({{"children", {middle}}}), b.add_node({{"mesh", mesh}})});
  const std::string path = b.write_gltf(test_dir() / "caps.gltf");

  GltfLimits exact;
  exact.max_vertices = 6;
  exact.max_triangles = 2;
  exact.max_node_depth = 3;
  EXPECT_EQ(load_gltf(path, exact).positions.size(), 6u);

  GltfLimits fewer_vertices = exact;
  fewer_vertices.max_vertices = 5;
  EXPECT_CONTAINS(thrown_message<InputError>([&] { load_gltf(path, fewer_vertices); }),
                  "brings the scene to 6 vertices after instancing, over the limit of 5 (GltfLimits::max_vertices)");
  GltfLimits fewer_triangles = exact;
  fewer_triangles.max_triangles = 1;
  EXPECT_CONTAINS(thrown_message<InputError>([&] { load_gltf(path, fewer_triangles); }), "over the limit of 1 (GltfLimits::max_triangles)");
  GltfLimits shallower = exact;
  shallower.max_node_depth = 2;
  EXPECT_CONTAINS(thrown_message<InputError>([&] { load_gltf(path, shallower); }), "node 0 is at depth 3 of the node hierarchy, over the limit of 2");
  GltfLimits flat_json;
  flat_json.max_json_depth = 3;  // the file nests 4 deep or more (root, meshes, a mesh, its primitives)
  EXPECT_CONTAINS(thrown_message<InputError>([&] { load_gltf(path, flat_json); }), "JSON nesting exceeds the limit of 3 levels");
  GltfLimits small_file;
  small_file.max_file_bytes = fs::file_size(path) - 1;
  EXPECT_CONTAINS(thrown_message<InputError>([&] { load_gltf(path, small_file); }), "over the limit of");
  small_file.max_file_bytes = fs::file_size(path);
  EXPECT_NO_THROW(load_gltf(path, small_file));
}

}  // namespace
}  // namespace sgb
