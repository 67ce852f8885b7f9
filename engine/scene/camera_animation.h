#pragma once
// The glTF file's animation of its camera node (issue 8): the node's world transform as a function
// of time, from the animation channels (translation, rotation, scale) that target the camera node or
// any of its ancestors, evaluated with the samplers' interpolation (STEP, LINEAR with slerp for
// rotations, CUBICSPLINE). Times before the first key hold the first value and after the last key
// the last one (glTF 2.0, 3.11). The camera's yfov is not animated.
#include <optional>
#include <string>
#include <vector>

#include "scene/camera.h"

namespace sgb {

class CameraAnimation {
 public:
  // One animated property of one node on the camera's chain.
  struct Channel {
    enum class Path { Translation, Rotation, Scale } path = Path::Translation;
    enum class Interpolation { Step, Linear, CubicSpline } interpolation = Interpolation::Linear;
    std::vector<float> times;        // strictly increasing, finite
    std::vector<glm::vec4> values;   // xyz (translation, scale) or xyzw (rotation); CUBICSPLINE:
                                     // in-tangent, value, out-tangent per key
  };
  // One node of the chain from the scene's root to the camera node, root first.
  struct Node {
    glm::vec3 translation{0.0f};
    glm::vec4 rotation{0.0f, 0.0f, 0.0f, 1.0f};  // quaternion xyzw
    glm::vec3 scale{1.0f};
    // A node given by "matrix": used as-is instead of the TRS above. glTF forbids animating such
    // a node, so a node with a matrix never has channels.
    std::optional<glm::dmat4> matrix;
    std::vector<Channel> channels;               // the ones targeting this node
  };

  std::string name;            // the animation's name, or "animation <index>"
  std::string source;          // the glTF file
  std::string camera_node;     // the camera node's label, for messages
  float yfov_deg = 40.0f;
  double start_s = 0.0, end_s = 0.0;  // the first and last key over all channels
  std::vector<Node> chain;

  // The camera at time t (seconds; clamped to [start_s, end_s]). Throws sgb::InputError naming the
  // file, the animation and the time when the transform there collapses the camera's axes.
  Camera at(double t_s) const;
};

}  // namespace sgb
