// Scene manifests: the shipped ones load; the glTF file and the camera resolve as documented
// (manifest keys over the glTF camera over a camera framing the bounds); bad manifests name the key.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "core/error.h"
#include "scene/manifest.h"
#include "scene/scene.h"

namespace sgb {
namespace {

namespace fs = std::filesystem;

std::string scene_file(const std::string& name) { return std::string(SGB_SCENES_DIR) + "/" + name; }

std::string write_manifest(const std::string& name, const std::string& text) {
  const fs::path dir = fs::path(SGB_TEST_OUTPUT_DIR) / "manifests";
  fs::create_directories(dir);
  const fs::path p = dir / name;
  std::ofstream(p) << text;
  return p.string();
}

std::string env_json() { return "\"environment\": { \"file\": \"" + scene_file("kloofendal_overcast_1k.hdr") + "\" }"; }

TEST(Manifest, EveryShippedManifestLoadsWithItsGltfAndCamera) {
  for (const char* name : {"paper.json", "cornell.json", "bunny.json", "dragon.json"}) {
    SCOPED_TRACE(name);
    const SceneManifest m = load_scene(scene_file(name));
    ASSERT_FALSE(m.gltf_path.empty());
    EXPECT_TRUE(fs::exists(m.gltf_path)) << m.gltf_path;
    EXPECT_TRUE(fs::exists(m.environment_path)) << m.environment_path;
    const Scene s = load_gltf(m.gltf_path);
    const Camera c = resolve_camera(m, &s);
    EXPECT_NO_THROW(camera_frame(c));
  }
}

TEST(Manifest, PaperCameraComesFromTheGltfNode) {
  const SceneManifest m = load_scene(scene_file("paper.json"));
  EXPECT_FALSE(m.camera.any());
  const Scene s = load_gltf(m.gltf_path);
  const Camera c = resolve_camera(m, &s);
  EXPECT_NEAR(c.eye.x, 1.6f, 1e-5f);
  EXPECT_NEAR(c.eye.y, 1.1f, 1e-5f);
  EXPECT_NEAR(c.eye.z, 2.2f, 1e-5f);
  EXPECT_NEAR(c.yfov_deg, 40.0f, 1e-4f);
}

TEST(Manifest, CameraKeysOverrideTheGltfCameraOneByOne) {
  const std::string path = write_manifest(
      "override.json", "{ \"gltf\": \"" + scene_file("paper_scene.glb") + "\", " + env_json() + ", \"camera\": { \"yfov_deg\": 25 } }");
  const SceneManifest m = load_scene(path);
  const Scene s = load_gltf(m.gltf_path);
  const Camera c = resolve_camera(m, &s);
  EXPECT_FLOAT_EQ(c.yfov_deg, 25.0f);
  EXPECT_NEAR(c.eye.x, 1.6f, 1e-5f) << "the eye stays the glTF camera's";
}

TEST(Manifest, WithoutAnyCameraTheBoundsAreFramed) {
  const SceneManifest m = load_scene(scene_file("bunny.json"));
  const Scene s = load_gltf(m.gltf_path);
  ASSERT_FALSE(s.camera.has_value());
  const Camera c = resolve_camera(m, &s);
  const glm::vec3 centre = 0.5f * (s.bounds_min + s.bounds_max);
  EXPECT_LT(glm::length(c.target - centre), 1e-5f);
  // Every corner of the bounds lands inside a square image.
  for (int i = 0; i < 8; ++i) {
    const glm::vec3 corner((i & 1) ? s.bounds_max.x : s.bounds_min.x, (i & 2) ? s.bounds_max.y : s.bounds_min.y,
                           (i & 4) ? s.bounds_max.z : s.bounds_min.z);
    glm::vec2 px;
    ASSERT_TRUE(project_direction(c, 100, 100, corner - c.eye, px));
    EXPECT_GE(px.x, 0.0f);
    EXPECT_LE(px.x, 100.0f);
    EXPECT_GE(px.y, 0.0f);
    EXPECT_LE(px.y, 100.0f);
  }
}

TEST(Manifest, MissingGltfFileNamesTheKey) {
  const std::string path = write_manifest("missing_gltf.json", "{ \"gltf\": \"nowhere.glb\", " + env_json() + " }");
  try {
    load_scene(path);
    FAIL() << "expected an error";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("'gltf'"), std::string::npos) << msg;
    EXPECT_NE(msg.find("nowhere.glb"), std::string::npos) << msg;
  }
}

TEST(Manifest, WrongTypeForGltfNamesTheKey) {
  const std::string path = write_manifest("gltf_number.json", "{ \"gltf\": 3, " + env_json() + " }");
  try {
    load_scene(path);
    FAIL() << "expected an error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("'gltf': expected a non-empty string"), std::string::npos) << e.what();
  }
}

TEST(Manifest, DegenerateResolvedCameraIsAnError) {
  // The override puts the target on the glTF camera's eye.
  const std::string path = write_manifest(
      "degenerate.json",
      "{ \"gltf\": \"" + scene_file("paper_scene.glb") + "\", " + env_json() + ", \"camera\": { \"target\": [1.6, 1.1, 2.2] } }");
  const SceneManifest m = load_scene(path);
  const Scene s = load_gltf(m.gltf_path);
  try {
    resolve_camera(m, &s);
    FAIL() << "expected an error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("degenerate.json"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("glTF file's"), std::string::npos) << e.what();
  }
}

TEST(Manifest, EnvironmentMapAloneHasNoGeometry) {
  const SceneManifest m = load_scene(scene_file("kloofendal_overcast_1k.hdr"));
  EXPECT_TRUE(m.gltf_path.empty());
  const Camera c = resolve_camera(m, nullptr);
  EXPECT_FLOAT_EQ(c.eye.x, 1.6f);  // the paper scene's camera
}

}  // namespace
}  // namespace sgb
