// The glTF camera animation (issue 8): small files built here, each with one triangle and a camera
// node whose animation's value at a few times is worked out by hand (LINEAR, slerp, STEP, the
// CUBICSPLINE Hermite of glTF 2.0 Appendix C, an animated parent, clamping outside the keys), the
// loader's checks of the samplers, and scenes/paper_dolly.glb against its still camera.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/log.h"
#include "scene/scene.h"
#include "support/test_helpers.h"

namespace sgb {
namespace {

using test::thrown_message;
using test::WarningCapture;

namespace fs = std::filesystem;
using nlohmann::json;

fs::path test_dir() { return test::fresh_test_dir("camera_animation_test"); }


// Builds small glTF files with a data-URI buffer, as gltf_test.cpp does: one triangle at the origin,
// a perspective camera (yfov 0.5 rad), nodes, and animations whose samplers are appended here.
class AnimationBuilder {
 public:
  AnimationBuilder() {
    doc_ = {{"asset", {{"version", "2.0"}}}};
    const std::vector<float> triangle = {0, 0, 0, 1, 0, 0, 0, 1, 0};
    const std::vector<float> up_z = {0, 0, 1, 0, 0, 1, 0, 0, 1};
    const int pos = add_floats(triangle, "VEC3"), nrm = add_floats(up_z, "VEC3");  // accessors 0 and 1
    const json primitive = {{"attributes", {{"POSITION", pos}, {"NORMAL", nrm}}}};
    doc_["meshes"] = json::array({{{"primitives", json::array({primitive})}}});
    doc_["cameras"] = json::array({{{"type", "perspective"}, {"perspective", {{"yfov", 0.5}, {"znear", 0.1}}}}});
    mesh_node_ = add_node({{"name", "triangle"}, {"mesh", 0}});
  }
  json& doc() { return doc_; }
  int mesh_node() const { return mesh_node_; }

  int add_bytes(const void* data, size_t size) {
    while (bin_.size() % 4) bin_.push_back(0);
    const auto* bytes = static_cast<const unsigned char*>(data);
    const json view = {{"buffer", 0}, {"byteOffset", bin_.size()}, {"byteLength", size}};
    bin_.insert(bin_.end(), bytes, bytes + size);
    return append("bufferViews", view);
  }
  // A FLOAT accessor of `type` (SCALAR, VEC3, VEC4) over `values`.
  int add_floats(const std::vector<float>& values, const char* type) {
    const size_t width = std::string(type) == "SCALAR" ? 1 : std::string(type) == "VEC3" ? 3 : 4;
    const int view = add_bytes(values.data(), values.size() * sizeof(float));
    return append("accessors",
                  {{"bufferView", view}, {"componentType", 5126}, {"count", values.size() / width}, {"type", type}});
  }
  int add_node(const json& node) { return append("nodes", node); }
  // A camera node (camera 0) with `fields`; the scene's roots are the triangle and `root`.
  int add_camera_node(json fields) {
    fields["camera"] = 0;
    return add_node(fields);
  }
  void set_roots(std::vector<int> roots) {
    roots.insert(roots.begin(), mesh_node_);
    doc_["scenes"] = json::array({{{"nodes", roots}}});
    doc_["scene"] = 0;
  }

  // One animation; `channels` are {sampler, node, path}, samplers {input, output, interpolation}.
  int add_animation(const std::string& name) {
    json a = {{"channels", json::array()}, {"samplers", json::array()}};
    if (!name.empty()) a["name"] = name;
    return append("animations", a);
  }
  // A sampler of `interpolation` over FLOAT times and FLOAT values of `type`, driving `path` of `node`.
  void add_channel(int animation, int node, const char* path, const std::vector<float>& times,
                   const std::vector<float>& values, const char* type, const char* interpolation = "LINEAR") {
    const int input = add_floats(times, "SCALAR"), output = add_floats(values, type);
    add_channel_accessors(animation, node, path, input, output, interpolation);
  }
  void add_channel_accessors(int animation, int node, const char* path, int input, int output,
                             const char* interpolation) {
    json& a = doc_["animations"][size_t(animation)];
    a["samplers"].push_back({{"input", input}, {"output", output}, {"interpolation", interpolation}});
    a["channels"].push_back({{"sampler", a["samplers"].size() - 1}, {"target", {{"node", node}, {"path", path}}}});
  }

  std::string write(const fs::path& path) {
    json doc = doc_;
    const std::string uri = "data:application/octet-stream;base64," + test::base64(bin_);
    doc["buffers"] = json::array({{{"byteLength", bin_.size()}, {"uri", uri}}});
    std::ofstream(path) << doc.dump(1);
    return path.string();
  }
  Scene load(const std::string& file_name) { return load_gltf(write(test_dir() / file_name)); }

 private:
  int append(const char* key, const json& item) {
    if (!doc_.contains(key)) doc_[key] = json::array();
    doc_[key].push_back(item);
    return int(doc_[key].size()) - 1;
  }
  json doc_;
  std::vector<unsigned char> bin_;
  int mesh_node_ = -1;
};

glm::dvec3 forward(const Camera& c) { return glm::dvec3(c.target) - glm::dvec3(c.eye); }

// Quaternion (x, y, z, w) of `deg` degrees about +Y; the camera's -Z then points at (-sin, 0, -cos).
std::vector<float> about_y(double deg) {
  const double h = 0.5 * deg * std::numbers::pi / 180.0;
  return {0.0f, float(std::sin(h)), 0.0f, float(std::cos(h))};
}
glm::dvec3 forward_about_y(double deg) {
  const double a = deg * std::numbers::pi / 180.0;
  return {-std::sin(a), 0.0, -std::cos(a)};
}

std::vector<float> concat(std::vector<float> a, const std::vector<float>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

// --- evaluation ----------------------------------------------------------------------------------

TEST(CameraAnimation, LinearTranslationIsInterpolatedBetweenKeys) {
  AnimationBuilder b;
  const int cam = b.add_camera_node({{"name", "cam"}});
  b.set_roots({cam});
  const int a = b.add_animation("move");
  b.add_channel(a, cam, "translation", {0.0f, 2.0f}, {0, 0, 0, 4, 2, -2}, "VEC3");
  const Scene s = b.load("linear.gltf");
  ASSERT_TRUE(s.camera_animation.has_value());
  const CameraAnimation& anim = *s.camera_animation;
  EXPECT_EQ(anim.name, "move");
  EXPECT_EQ(anim.camera_node, "node 'cam' (1)");
  EXPECT_EQ(anim.start_s, 0.0);
  EXPECT_EQ(anim.end_s, 2.0);
  EXPECT_NEAR(anim.yfov_deg, 0.5 * 180.0 / std::numbers::pi, 1e-4);
  ASSERT_EQ(anim.chain.size(), 1u);
  const Camera mid = anim.at(1.0);
  EXPECT_VEC3_NEAR(mid.eye, glm::dvec3(2, 1, -1), 1e-6);
  EXPECT_VEC3_NEAR(mid.target, glm::dvec3(2, 1, -2), 1e-6);  // unrotated: looking down -Z
  EXPECT_VEC3_NEAR(mid.up, glm::dvec3(0, 1, 0), 1e-6);
  EXPECT_VEC3_NEAR(anim.at(0.5).eye, glm::dvec3(1, 0.5, -0.5), 1e-6);
  EXPECT_EQ(anim.at(0.5).yfov_deg, s.camera->yfov_deg);
}

TEST(CameraAnimation, LinearRotationIsSlerpedNotLerped) {
  AnimationBuilder b;
  const int cam = b.add_camera_node({{"translation", {1, 2, 3}}});
  b.set_roots({cam});
  const int a = b.add_animation("turn");
  b.add_channel(a, cam, "rotation", {0.0f, 1.0f}, concat(about_y(0), about_y(90)), "VEC4");
  const Scene s = b.load("slerp.gltf");
  ASSERT_TRUE(s.camera_animation.has_value());
  const Camera half = s.camera_animation->at(0.5);
  EXPECT_VEC3_NEAR(half.eye, glm::dvec3(1, 2, 3), 1e-6);
  EXPECT_VEC3_NEAR(forward(half), forward_about_y(45), 1e-6);
  EXPECT_VEC3_NEAR(half.up, glm::dvec3(0, 1, 0), 1e-6);
  // A quarter of the way: slerp turns 22.5 degrees; a normalised lerp would turn 21.6.
  EXPECT_VEC3_NEAR(forward(s.camera_animation->at(0.25)), forward_about_y(22.5), 1e-5);
  EXPECT_VEC3_NEAR(forward(s.camera_animation->at(1.0)), forward_about_y(90), 1e-6);
}

TEST(CameraAnimation, SlerpTakesTheShorterArc) {
  AnimationBuilder b;
  const int cam = b.add_camera_node({});
  b.set_roots({cam});
  const int a = b.add_animation("turn");
  // -q is the same 90-degree turn; interpolating towards it literally would go 270 degrees round.
  std::vector<float> negated = about_y(90);
  for (float& x : negated) x = -x;
  b.add_channel(a, cam, "rotation", {0.0f, 1.0f}, concat(about_y(0), negated), "VEC4");
  const Scene s = b.load("shorter.gltf");
  ASSERT_TRUE(s.camera_animation.has_value());
  EXPECT_VEC3_NEAR(forward(s.camera_animation->at(0.5)), forward_about_y(45), 1e-6);
}

TEST(CameraAnimation, StepHoldsTheKeyAtOrBeforeTheTime) {
  AnimationBuilder b;
  const int cam = b.add_camera_node({});
  b.set_roots({cam});
  const int a = b.add_animation("jump");
  b.add_channel(a, cam, "translation", {0.0f, 1.0f, 2.0f}, {0, 0, 0, 5, 0, 0, 10, 0, 0}, "VEC3", "STEP");
  const Scene s = b.load("step.gltf");
  ASSERT_TRUE(s.camera_animation.has_value());
  const CameraAnimation& anim = *s.camera_animation;
  EXPECT_EQ(anim.at(0.99).eye.x, 0.0f);
  EXPECT_EQ(anim.at(1.0).eye.x, 5.0f);
  EXPECT_EQ(anim.at(1.99).eye.x, 5.0f);
  EXPECT_EQ(anim.at(2.0).eye.x, 10.0f);
}

TEST(CameraAnimation, CubicSplineIsTheHermiteOfAppendixC) {
  AnimationBuilder b;
  const int cam = b.add_camera_node({});
  b.set_roots({cam});
  const int a = b.add_animation("curve");
  // Keys at 1 s and 3 s (dt = 2): v0 = 0 with out-tangent b0 = (1, 0, 0); v1 = (4, 0, 0) with
  // in-tangent a1 = (0, 2, 0). The unused tangents (a0, b1) are wild, so using them would show.
  b.add_channel(a, cam, "translation", {1.0f, 3.0f},
                {9, 9, 9, 0, 0, 0, 1, 0, 0,  //
                 0, 2, 0, 4, 0, 0, 7, 7, 7},
                "VEC3", "CUBICSPLINE");
  const Scene s = b.load("cubic.gltf");
  ASSERT_TRUE(s.camera_animation.has_value());
  const CameraAnimation& anim = *s.camera_animation;
  // u = 0.5: h00 = 0.5, h10 = 0.125, h01 = 0.5, h11 = -0.125;
  // p = 0.5 v1 + 2 (0.125 b0 - 0.125 a1) = (2.25, -0.5, 0).
  EXPECT_VEC3_NEAR(anim.at(2.0).eye, glm::dvec3(2.25, -0.5, 0), 1e-6);
  // u = 0.25: h10 = 0.140625, h01 = 0.15625, h11 = -0.046875;
  // p = 0.15625 v1 + 2 (0.140625 b0 - 0.046875 a1) = (0.90625, -0.1875, 0).
  EXPECT_VEC3_NEAR(anim.at(1.5).eye, glm::dvec3(0.90625, -0.1875, 0), 1e-6);
  EXPECT_VEC3_NEAR(anim.at(1.0).eye, glm::dvec3(0, 0, 0), 1e-6);
  EXPECT_VEC3_NEAR(anim.at(0.0).eye, glm::dvec3(0, 0, 0), 1e-6);  // the value, not the in-tangent
  EXPECT_VEC3_NEAR(anim.at(9.0).eye, glm::dvec3(4, 0, 0), 1e-6);  // the value, not the out-tangent
}

TEST(CameraAnimation, CubicSplineRotationIsNormalized) {
  AnimationBuilder b;
  const int cam = b.add_camera_node({});
  b.set_roots({cam});
  const int a = b.add_animation("curve");
  // Zero tangents: the midpoint is (q0 + q1) / 2, of length cos(22.5 deg), until normalised.
  const std::vector<float> zero = {0, 0, 0, 0};
  const std::vector<float> key0 = concat(concat(zero, about_y(0)), zero);
  const std::vector<float> key1 = concat(concat(zero, about_y(90)), zero);
  const std::vector<float> keys = concat(key0, key1);
  b.add_channel(a, cam, "rotation", {0.0f, 1.0f}, keys, "VEC4", "CUBICSPLINE");
  const Scene s = b.load("cubic_rotation.gltf");
  ASSERT_TRUE(s.camera_animation.has_value());
  const Camera half = s.camera_animation->at(0.5);
  EXPECT_VEC3_NEAR(forward(half), forward_about_y(45), 1e-6);
  EXPECT_NEAR(glm::length(half.up), 1.0, 1e-6);
}

TEST(CameraAnimation, NormalizedShortRotationsAreDecoded) {
  AnimationBuilder b;
  const int cam = b.add_camera_node({});
  b.set_roots({cam});
  const int a = b.add_animation("turn");
  const int input = b.add_floats({0.0f, 1.0f}, "SCALAR");
  // SHORT normalized: 23170 / 32767 = 0.70711 (cos 45 deg), 32767 is 1.
  const std::vector<int16_t> keys = {0, 0, 0, 32767, 0, 23170, 0, 23170};
  const int view = b.add_bytes(keys.data(), keys.size() * sizeof(int16_t));
  b.doc()["accessors"].push_back(
      {{"bufferView", view}, {"componentType", 5122}, {"normalized", true}, {"count", 2}, {"type", "VEC4"}});
  b.add_channel_accessors(a, cam, "rotation", input, int(b.doc()["accessors"].size()) - 1, "LINEAR");
  const Scene s = b.load("short.gltf");
  ASSERT_TRUE(s.camera_animation.has_value());
  EXPECT_VEC3_NEAR(forward(s.camera_animation->at(1.0)), forward_about_y(90), 1e-4);
  EXPECT_VEC3_NEAR(forward(s.camera_animation->at(0.5)), forward_about_y(45), 1e-4);
}

TEST(CameraAnimation, AnAnimatedParentMovesTheCamera) {
  AnimationBuilder b;
  // root (matrix: +10 x, not animated) -> rig (translation (0, 1, 0), rotation animated) -> camera at (0, 0, 2).
  const int cam = b.add_camera_node({{"name", "cam"}, {"translation", {0, 0, 2}}});
  const int rig = b.add_node({{"name", "rig"}, {"translation", {0, 1, 0}}, {"children", {cam}}});
  const int root = b.add_node({{"matrix", {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 10, 0, 0, 1}}, {"children", {rig}}});
  b.set_roots({root});
  const int a = b.add_animation("orbit");
  b.add_channel(a, rig, "rotation", {0.0f, 1.0f}, concat(about_y(0), about_y(90)), "VEC4");
  const Scene s = b.load("parent.gltf");
  ASSERT_TRUE(s.camera_animation.has_value());
  const CameraAnimation& anim = *s.camera_animation;
  ASSERT_EQ(anim.chain.size(), 3u);
  EXPECT_TRUE(anim.chain[0].matrix.has_value());
  EXPECT_EQ(anim.chain[1].channels.size(), 1u);
  EXPECT_TRUE(anim.chain[2].channels.empty());
  EXPECT_EQ(anim.camera_node, "node 'cam' (1)");
  // t = 0: the still camera.
  EXPECT_VEC3_NEAR(anim.at(0.0).eye, glm::dvec3(s.camera->eye), 1e-6);
  EXPECT_VEC3_NEAR(anim.at(0.0).eye, glm::dvec3(10, 1, 2), 1e-6);
  // t = 1: the rig turned 90 degrees about +Y takes (0, 0, 2) to (2, 0, 0), still looking at the rig.
  const Camera end = anim.at(1.0);
  EXPECT_VEC3_NEAR(end.eye, glm::dvec3(12, 1, 0), 1e-6);
  EXPECT_VEC3_NEAR(forward(end), glm::dvec3(-1, 0, 0), 1e-6);
  const double r = std::sqrt(2.0);
  EXPECT_VEC3_NEAR(anim.at(0.5).eye, glm::dvec3(10 + r, 1, r), 1e-6);
}

TEST(CameraAnimation, TimesOutsideTheKeysAreClamped) {
  AnimationBuilder b;
  const int cam = b.add_camera_node({});
  b.set_roots({cam});
  const int a = b.add_animation("late");
  b.add_channel(a, cam, "translation", {1.0f, 2.0f}, {1, 0, 0, 3, 0, 0}, "VEC3");
  b.add_channel(a, cam, "rotation", {0.5f, 1.5f}, concat(about_y(0), about_y(90)), "VEC4");
  const Scene s = b.load("clamp.gltf");
  ASSERT_TRUE(s.camera_animation.has_value());
  const CameraAnimation& anim = *s.camera_animation;
  EXPECT_EQ(anim.start_s, 0.5);  // over all channels
  EXPECT_EQ(anim.end_s, 2.0);
  EXPECT_VEC3_NEAR(anim.at(-3.0).eye, glm::dvec3(1, 0, 0), 1e-6);
  EXPECT_VEC3_NEAR(forward(anim.at(-3.0)), forward_about_y(0), 1e-6);
  EXPECT_VEC3_NEAR(anim.at(0.75).eye, glm::dvec3(1, 0, 0), 1e-6);  // before the translation's first key
  EXPECT_VEC3_NEAR(forward(anim.at(0.75)), forward_about_y(22.5), 1e-5);
  EXPECT_VEC3_NEAR(anim.at(7.0).eye, glm::dvec3(3, 0, 0), 1e-6);
  EXPECT_VEC3_NEAR(forward(anim.at(7.0)), forward_about_y(90), 1e-6);
  EXPECT_VEC3_NEAR(anim.at(1.75).eye, glm::dvec3(2.5, 0, 0), 1e-6);
  EXPECT_VEC3_NEAR(forward(anim.at(1.75)), forward_about_y(90), 1e-6);  // after the rotation's last key
}

TEST(CameraAnimation, ACollapsedTransformNamesTheAnimationAndTime) {
  AnimationBuilder b;
  const int cam = b.add_camera_node({{"name", "cam"}});
  b.set_roots({cam});
  const int a = b.add_animation("shrink");
  b.add_channel(a, cam, "scale", {0.0f, 1.0f}, {1, 1, 1, 0, 0, 0}, "VEC3");
  const Scene s = b.load("collapse.gltf");
  ASSERT_TRUE(s.camera_animation.has_value());
  EXPECT_NO_THROW(s.camera_animation->at(0.5));
  const std::string message = thrown_message<InputError>([&] { s.camera_animation->at(1.0); });
  EXPECT_CONTAINS(message, "collapse.gltf");
  EXPECT_CONTAINS(message, "animation 'shrink'");
  EXPECT_CONTAINS(message, "node 'cam' (1)");
  EXPECT_CONTAINS(message, "t = 1 s");
  // Later times are clamped to the last key, where it collapsed.
  EXPECT_CONTAINS(thrown_message<InputError>([&] { s.camera_animation->at(3.0); }), "t = 1 s");
}

// --- which animation -----------------------------------------------------------------------------

TEST(CameraAnimationLoader, ASceneWithoutAnimationHasNone) {
  AnimationBuilder b;
  b.set_roots({b.add_camera_node({{"translation", {0, 0, 3}}})});
  const Scene s = b.load("still.gltf");
  ASSERT_TRUE(s.camera.has_value());
  EXPECT_FALSE(s.camera_animation.has_value());
}

TEST(CameraAnimationLoader, OtherNodesAndWeightsAreIgnored) {
  AnimationBuilder b;
  const int cam = b.add_camera_node({});
  b.set_roots({cam});
  const int a = b.add_animation("other");
  b.add_channel(a, b.mesh_node(), "translation", {0.0f, 1.0f}, {0, 0, 0, 1, 1, 1}, "VEC3");
  b.add_channel(a, cam, "weights", {0.0f, 1.0f}, {0, 1}, "SCALAR");
  const Scene s = b.load("other.gltf");
  EXPECT_FALSE(s.camera_animation.has_value());
}

TEST(CameraAnimationLoader, TheFirstAnimationOfTheCameraIsUsedAndLaterOnesWarn) {
  AnimationBuilder b;
  const int cam = b.add_camera_node({{"name", "cam"}});
  b.set_roots({cam});
  const int other = b.add_animation("spin_triangle");
  b.add_channel(other, b.mesh_node(), "rotation", {0.0f, 1.0f}, concat(about_y(0), about_y(90)), "VEC4");
  const int first = b.add_animation("");
  // A channel of another node first: not on the chain, so ignored.
  b.add_channel(first, b.mesh_node(), "translation", {0.0f, 1.0f}, {0, 0, 0, 9, 9, 9}, "VEC3");
  b.add_channel(first, cam, "translation", {0.0f, 1.0f}, {0, 0, 0, 1, 0, 0}, "VEC3");
  const int later = b.add_animation("later");
  b.add_channel(later, cam, "translation", {0.0f, 1.0f}, {0, 0, 0, 0, 5, 0}, "VEC3");
  WarningCapture capture;
  const Scene s = b.load("two.gltf");
  ASSERT_TRUE(s.camera_animation.has_value());
  EXPECT_EQ(s.camera_animation->name, "animation 1");
  EXPECT_VEC3_NEAR(s.camera_animation->at(1.0).eye, glm::dvec3(1, 0, 0), 1e-6);
  EXPECT_EQ(capture.count_containing("animation 'later' (2) also moves node 'cam' (1)"), 1u) << capture.all();
  EXPECT_EQ(capture.count_containing("only the first, animation 1, is used"), 1u) << capture.all();
}

// --- the loader's checks -------------------------------------------------------------------------

TEST(CameraAnimationLoader, DecreasingTimesAreRefused) {
  AnimationBuilder b;
  const int cam = b.add_camera_node({});
  b.set_roots({cam});
  const int a = b.add_animation("move");
  b.add_channel(a, cam, "translation", {0.0f, 2.0f, 1.0f}, {0, 0, 0, 1, 0, 0, 2, 0, 0}, "VEC3");
  const std::string message = thrown_message<InputError>([&] { b.load("decreasing.gltf"); });
  EXPECT_CONTAINS(message,
                  "decreasing.gltf: animation 'move' (0): channel 0 sampler 0: input accessor 2 element 2 is 1 s");
  EXPECT_CONTAINS(message, "strictly increasing");
}

TEST(CameraAnimationLoader, AnOutputCountMismatchIsRefused) {
  AnimationBuilder b;
  const int cam = b.add_camera_node({});
  b.set_roots({cam});
  const int a = b.add_animation("move");
  b.add_channel(a, cam, "translation", {0.0f, 1.0f}, {0, 0, 0, 1, 0, 0, 2, 0, 0}, "VEC3");
  const std::string message = thrown_message<InputError>([&] { b.load("count.gltf"); });
  EXPECT_CONTAINS(message,
                  "animation 'move' (0): channel 0 sampler 0: translation output accessor 3 has 3 elements, "
                  "expected 2");

  AnimationBuilder cubic;
  const int cam2 = cubic.add_camera_node({});
  cubic.set_roots({cam2});
  const int c = cubic.add_animation("curve");
  cubic.add_channel(c, cam2, "translation", {0.0f, 1.0f}, {0, 0, 0, 1, 0, 0}, "VEC3", "CUBICSPLINE");
  EXPECT_CONTAINS(thrown_message<InputError>([&] { cubic.load("cubic_count.gltf"); }),
                  "animation 'curve' (0): channel 0 sampler 0: translation output accessor 3 has 2 elements, "
                  "expected 6");
}

TEST(CameraAnimationLoader, AVec3RotationIsRefused) {
  AnimationBuilder b;
  const int cam = b.add_camera_node({});
  b.set_roots({cam});
  const int a = b.add_animation("turn");
  b.add_channel(a, cam, "rotation", {0.0f, 1.0f}, {0, 0, 0, 0, 1, 0}, "VEC3");
  const std::string message = thrown_message<InputError>([&] { b.load("vec3_rotation.gltf"); });
  EXPECT_CONTAINS(message,
                  "animation 'turn' (0): channel 0 sampler 0: rotation output accessor 3 has type VEC3, expected VEC4");
}

TEST(CameraAnimationLoader, AChannelOnAMatrixNodeIsRefused) {
  AnimationBuilder b;
  const int cam = b.add_camera_node({{"name", "cam"}, {"matrix", {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 5, 1}}});
  b.set_roots({cam});
  const int a = b.add_animation("move");
  b.add_channel(a, cam, "translation", {0.0f, 1.0f}, {0, 0, 0, 1, 0, 0}, "VEC3");
  const std::string message = thrown_message<InputError>([&] { b.load("matrix.gltf"); });
  EXPECT_CONTAINS(message,
                  "animation 'move' (0): channel 0 animates the translation of node 'cam' (1), which is given by "
                  "a matrix");
}

TEST(CameraAnimationLoader, BadSamplersAreRefusedNamingTheAnimation) {
  {
    AnimationBuilder b;
    const int cam = b.add_camera_node({});
    b.set_roots({cam});
    const int a = b.add_animation("");
    b.add_channel(a, cam, "translation", {0.0f, 1.0f}, {0, 0, 0, 1, 0, 0}, "VEC3", "BEZIER");
    EXPECT_CONTAINS(thrown_message<InputError>([&] { b.load("interpolation.gltf"); }),
                    "animation 0: channel 0 sampler 0: interpolation 'BEZIER', expected LINEAR, STEP or CUBICSPLINE");
  }
  {
    AnimationBuilder b;
    const int cam = b.add_camera_node({});
    b.set_roots({cam});
    const int a = b.add_animation("move");
    b.add_channel(a, cam, "translation", {0.0f, NAN}, {0, 0, 0, 1, 0, 0}, "VEC3");
    EXPECT_CONTAINS(thrown_message<InputError>([&] { b.load("nan_time.gltf"); }),
                    "animation 'move' (0): channel 0 sampler 0: input accessor 2 element 1 is nan, "
                    "expected a finite time");
  }
  {
    AnimationBuilder b;
    const int cam = b.add_camera_node({});
    b.set_roots({cam});
    const int a = b.add_animation("move");
    b.add_channel(a, cam, "translation", {0.0f, 1.0f}, {0, 0, 0, 1, 0, 0}, "VEC3");
    b.doc()["animations"][0]["channels"][0]["sampler"] = 4;
    EXPECT_CONTAINS(thrown_message<InputError>([&] { b.load("sampler_index.gltf"); }),
                    "animation 'move' (0): channel 0: sampler 4 is out of range (the animation has 1 sampler)");
  }
  {
    AnimationBuilder b;
    const int cam = b.add_camera_node({});
    b.set_roots({cam});
    const int a = b.add_animation("turn");
    b.add_channel(a, cam, "rotation", {0.0f, 1.0f}, concat(about_y(0), {0, 0, 0, 0}), "VEC4");
    EXPECT_CONTAINS(thrown_message<InputError>([&] { b.load("zero_quaternion.gltf"); }),
                    "animation 'turn' (0): channel 0 sampler 0: rotation output accessor 3 element 1 is the "
                    "quaternion (0, 0, 0, 0)");
  }
}

// --- the shipped dolly ---------------------------------------------------------------------------

TEST(CameraAnimationScenes, PaperDollyStartsAtTheStillCameraAndKeepsAiming) {
  const fs::path path = fs::path(SGB_SCENES_DIR) / "paper_dolly.glb";
  ASSERT_TRUE(fs::exists(path)) << path << " is missing: tools/scripts/make_paper_dolly.py writes it";
  const Scene s = load_gltf(path.string());
  ASSERT_TRUE(s.camera.has_value());
  ASSERT_TRUE(s.camera_animation.has_value());
  const CameraAnimation& anim = *s.camera_animation;
  EXPECT_EQ(anim.name, "dolly");
  EXPECT_EQ(anim.start_s, 0.0);
  EXPECT_EQ(anim.end_s, 2.0);
  const Camera start = anim.at(0.0);
  EXPECT_VEC3_NEAR(start.eye, s.camera->eye, 1e-4);
  EXPECT_VEC3_NEAR(start.target, s.camera->target, 1e-4);
  EXPECT_VEC3_NEAR(start.up, s.camera->up, 1e-4);
  // The dolly turns the still camera about the vertical axis through the point where its view ray
  // passes closest to the scene's vertical centre line (x = z = 0 for the paper scene, whose floor
  // spans [-1.5, 1.5] in x and z): always aimed there, from the same distance, never rolling.
  const glm::dvec3 eye0(s.camera->eye), forward0 = glm::normalize(forward(*s.camera));
  const double along =
      -(eye0.x * forward0.x + eye0.z * forward0.z) / (forward0.x * forward0.x + forward0.z * forward0.z);
  const glm::dvec3 aim = eye0 + along * forward0;
  EXPECT_LT(glm::length(aim - glm::dvec3(0.0, 0.3, 0.0)), 0.1);  // near the target scenes/README.md gives
  const double distance = glm::length(aim - eye0);
  for (double t = 0.0; t <= 2.0; t += 0.125) {
    const Camera c = anim.at(t);
    const glm::dvec3 f = glm::normalize(forward(c));
    EXPECT_GT(glm::dot(f, glm::normalize(aim - glm::dvec3(c.eye))), 1.0 - 1e-6) << "t = " << t;
    EXPECT_NEAR(glm::length(aim - glm::dvec3(c.eye)), distance, 1e-3 * distance) << "t = " << t;
    const glm::dvec3 right = glm::normalize(glm::cross(f, glm::dvec3(0, 1, 0)));
    EXPECT_NEAR(glm::dot(glm::dvec3(c.up), right), 0.0, 1e-5) << "t = " << t;
    EXPECT_NEAR(c.eye.y, s.camera->eye.y, 1e-5) << "t = " << t;
  }
  // 20 degrees about the vertical axis, on a horizontal radius r: a chord of 2 r sin(10 deg).
  const double radius = std::hypot(eye0.x - aim.x, eye0.z - aim.z);
  const double chord = 2.0 * radius * std::sin(10.0 * std::numbers::pi / 180.0);
  EXPECT_NEAR(glm::length(glm::dvec3(anim.at(2.0).eye) - eye0), chord, 1e-4);
}

}  // namespace
}  // namespace sgb
