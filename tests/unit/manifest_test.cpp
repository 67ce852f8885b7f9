// Scene manifests: the shipped ones load; the glTF file and the camera resolve as documented
// (manifest keys over the glTF camera over a camera framing the bounds); bad manifests name the key.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "core/error.h"
#include "scene/manifest.h"
#include "scene/scene.h"
#include "scene/sequence.h"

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
  for (const char* name : {"paper.json", "paper_orbit.json", "paper_dolly.json", "cornell.json", "bunny.json", "dragon.json", "bunny_floor.json"}) {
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

// ---------------------------------------------------------------------------------------------
// Sequences (scene/sequence.h): frame ranges, '#' paths, the manifest's animation block.

TEST(Sequence, FrameRangesParseAndBadOnesNameTheOption) {
  FrameRange r = parse_frame_range("3-27");
  EXPECT_EQ(r.first, 3);
  EXPECT_EQ(r.last, 27);
  EXPECT_EQ(r.count(), 25);
  r = parse_frame_range("7");
  EXPECT_EQ(r.first, 7);
  EXPECT_EQ(r.count(), 1);
  EXPECT_EQ(parse_frame_range("0-0").count(), 1);
  for (const char* bad : {"", "-3", "5-2", "a-b", "1-", "-", "1-2-3", "1.5", " 1-2", "1-99999999999", "0-1000000"}) {
    SCOPED_TRACE(bad);
    try {
      parse_frame_range(bad);
      ADD_FAILURE() << "accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("--frames"), std::string::npos) << e.what();
    }
  }
}

TEST(Sequence, HashesBecomeTheZeroPaddedFrameNumber) {
  EXPECT_EQ(frame_path("out/frame_####.exr", 7), "out/frame_0007.exr");
  EXPECT_EQ(frame_path("out/f#.exr", 12), "out/f12.exr") << "a short run does not cut the number";
  EXPECT_EQ(frame_path("a##/b_###.exr", 3), "a##/b_003.exr") << "the last run is the frame number";
  EXPECT_EQ(frame_path("out/shot.exr", 5), "out/shot0005.exr") << "no '#': four digits before the extension";
  EXPECT_TRUE(has_frame_placeholder("x_#.exr"));
  EXPECT_FALSE(has_frame_placeholder("x.exr"));
}

TEST(Sequence, OrbitAndEnvironmentFollowTheManifest) {
  const std::string path = write_manifest("orbit.json", R"({ "environment": { "file": ")" +
                                                            scene_file("kloofendal_overcast_1k.hdr") +
                                                            R"(", "rotation_deg": 10 },
      "camera": { "eye": [0, 0, 2], "target": [0, 0, 0] },
      "animation": { "fps": 10, "environment_deg_per_s": 30, "orbit": { "deg_per_s": 90 } } })");
  const SceneManifest m = load_scene(path);
  EXPECT_DOUBLE_EQ(m.animation.fps, 10.0);
  const Sequence seq(m, nullptr);
  EXPECT_EQ(seq.motion(), Sequence::Motion::Orbit) << "auto picks the orbit when there is no glTF animation";
  const SequenceFrame f1 = seq.at(1), f11 = seq.at(11);
  EXPECT_DOUBLE_EQ(f1.time_s, 0.0);
  EXPECT_DOUBLE_EQ(f11.time_s, 1.0);
  EXPECT_NEAR(f1.camera.eye.z, 2.0f, 1e-6f);
  // One second at 90 deg/s about +Y through the target: +Z turns to +X.
  EXPECT_NEAR(f11.camera.eye.x, 2.0f, 1e-5f);
  EXPECT_NEAR(f11.camera.eye.z, 0.0f, 1e-5f);
  EXPECT_NEAR(f11.camera.target.x, 0.0f, 1e-6f);
  EXPECT_NEAR(f11.camera.up.y, 1.0f, 1e-6f);
  EXPECT_FLOAT_EQ(f1.env_rotation_deg, 10.0f);
  EXPECT_FLOAT_EQ(f11.env_rotation_deg, 40.0f);
  // The command line overrides: a static camera, another speed.
  SequenceOverrides o;
  o.camera = SceneManifest::Animation::Camera::Static;
  o.environment_deg_per_s = -20.0;
  const Sequence still(m, nullptr, o);
  EXPECT_EQ(still.motion(), Sequence::Motion::Static);
  EXPECT_NEAR(still.at(11).camera.eye.z, 2.0f, 1e-6f);
  EXPECT_FLOAT_EQ(still.at(11).env_rotation_deg, -10.0f);
}

TEST(Sequence, AnimationAsksThatCannotBeMetAreErrors) {
  const auto fails = [](const std::string& name, const std::string& animation, const std::string& key) {
    SCOPED_TRACE(name);
    const std::string path = write_manifest(name, "{ " + env_json() + ", \"animation\": " + animation + " }");
    try {
      const SceneManifest m = load_scene(path);
      const Sequence seq(m, nullptr);
      ADD_FAILURE() << "accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
  };
  fails("anim_bad_key.json", R"({ "speed": 3 })", "animation.speed");
  fails("anim_bad_camera.json", R"({ "camera": "dolly" })", "animation.camera");
  fails("anim_orbit_without_speed.json", R"({ "camera": "orbit" })", "animation.camera");
  fails("anim_orbit_no_deg.json", R"({ "orbit": { "axis": [0, 1, 0] } })", "animation.orbit.deg_per_s");
  fails("anim_zero_axis.json", R"({ "orbit": { "deg_per_s": 5, "axis": [0, 0, 0] } })", "animation.orbit.axis");
  fails("anim_fps.json", R"({ "fps": 0 })", "animation.fps");
  fails("anim_gltf.json", R"({ "camera": "gltf" })", "no animation of its camera node");
}

}  // namespace
}  // namespace sgb
