#pragma once
// Sequences (issue 8): which frames to render, where each one goes, and what each one shows.
//
// Frame f shows time t = (f - 1) / fps (frame 1 at t = 0, as in Blender). The camera follows the
// manifest's "animation" block (scene/manifest.h): the glTF file's animation of its camera node, an
// orbit of the still camera, or nothing; the environment turns about +Y at environment_deg_per_s.
// Output paths use Blender's convention: the last run of '#' in the path becomes the frame number,
// zero-padded to the run's length; a path without '#' gets four digits before its extension.
#include <optional>
#include <string>
#include <vector>

#include "scene/camera.h"
#include "scene/camera_animation.h"
#include "scene/manifest.h"

namespace sgb {

struct Scene;

struct FrameRange {
  int first = 1, last = 1;  // inclusive, first <= last, both >= 0
  int count() const { return last - first + 1; }
};

// "A-B" or "N". Throws sgb::InputError naming `option` and the text for anything else (negative,
// reversed, not a number, more than kMaxSequenceFrames frames).
FrameRange parse_frame_range(const std::string& text, const std::string& option = "--frames");
constexpr int kMaxSequenceFrames = 1000000;

// The path of frame `frame` under `pattern` (see above).
std::string frame_path(const std::string& pattern, int frame);
bool has_frame_placeholder(const std::string& pattern);

// What the command line can change of the manifest's animation.
struct SequenceOverrides {
  std::optional<double> fps;
  std::optional<double> environment_deg_per_s;
  std::optional<double> orbit_deg_per_s;  // orbits about the manifest's (or the default) centre and axis
  std::optional<SceneManifest::Animation::Camera> camera;
};

struct SequenceFrame {
  int frame = 1;
  double time_s = 0.0;
  Camera camera;
  float env_rotation_deg = 0.0f;
};

class Sequence {
 public:
  enum class Motion { Static, Gltf, Orbit };

  // Throws sgb::InputError (naming the manifest) when the animation asked for cannot be had: "gltf"
  // without a glTF camera animation, "orbit" without a speed.
  Sequence(const SceneManifest& manifest, const Scene* scene, const SequenceOverrides& overrides = {});

  // Throws sgb::InputError when the glTF animation's transform collapses the camera at that time.
  SequenceFrame at(int frame) const;
  Motion motion() const { return motion_; }
  double fps() const { return fps_; }
  double environment_deg_per_s() const { return env_speed_; }
  std::string describe() const;  // one line for the tools: the camera's motion and the environment's

 private:
  std::string source_;                // the manifest, for messages
  float base_rotation_deg_ = 0.0f;
  std::optional<CameraAnimation> animation_;
  Motion motion_ = Motion::Static;
  double fps_ = 24.0, env_speed_ = 0.0;
  Camera still_;                      // resolve_camera's camera
  SceneManifest::Animation::Orbit orbit_;
};

}  // namespace sgb
