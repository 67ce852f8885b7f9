// CameraAnimation::at: the glTF samplers of the camera's chain evaluated at one time, in double
// precision (glTF 2.0, 3.11 "Animations" and Appendix C "Interpolation"), then the camera derived
// from the composed transform exactly as the loader's choose_camera derives the still camera, so that
// an animation without channels reproduces the still camera.
#include "scene/camera_animation.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/quaternion.hpp>

#include "core/error.h"

namespace sgb {
namespace {

using Channel = CameraAnimation::Channel;

// Names come from the file: one readable line however hostile (as the loader's printable()).
std::string shown(const std::string& s) {
  std::string out;
  for (const char c : s) out += (static_cast<unsigned char>(c) < 0x20 || c == 0x7F) ? '?' : c;
  return out;
}

bool all_finite(const glm::dmat4& m) {
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 4; ++r)
      if (!std::isfinite(m[c][r])) return false;
  return true;
}

// The value of key k (CUBICSPLINE stores in-tangent, value, out-tangent per key).
glm::dvec4 key_value(const Channel& c, size_t k) {
  return glm::dvec4(c.values[c.interpolation == Channel::Interpolation::CubicSpline ? 3 * k + 1 : k]);
}

// Spherical linear interpolation of unit quaternions (xyzw) along the shorter arc: q and -q are the
// same rotation, and glTF asks for the shortest path. The angle comes from atan2 of the chord
// lengths, which stays accurate for nearly equal keys where acos(dot) loses half the digits.
glm::dvec4 slerp_shorter(glm::dvec4 a, glm::dvec4 b, double u) {
  a = glm::normalize(a);
  b = glm::normalize(b);
  if (glm::dot(a, b) < 0.0) b = -b;
  // omega: the angle between a and b on the unit sphere of R^4 (half the rotation angle between them).
  const double omega = 2.0 * std::atan2(glm::length(a - b), glm::length(a + b));
  const double s = std::sin(omega);
  if (s < 1e-12) return glm::normalize(glm::mix(a, b, u));  // equal keys: the chord is the arc
  return (std::sin((1.0 - u) * omega) / s) * a + (std::sin(u * omega) / s) * b;
}

// One channel at time t (any t: before the first key the first value holds, after the last key the
// last). Rotations come back unnormalised for the caller to check and normalise.
glm::dvec4 sample(const Channel& c, double t) {
  const std::vector<float>& times = c.times;
  const size_t n = times.size();
  if (t <= double(times.front())) return key_value(c, 0);
  if (t >= double(times.back())) return key_value(c, n - 1);
  // k: the last key at or before t; k + 1 < n because t is before the last key.
  const auto before = [](double x, float key) { return x < double(key); };
  const auto after = std::upper_bound(times.begin(), times.end(), t, before);
  const size_t k = size_t(after - times.begin()) - 1;
  const double t0 = times[k], dt = double(times[k + 1]) - t0, u = (t - t0) / dt;
  switch (c.interpolation) {
    case Channel::Interpolation::Step: return key_value(c, k);
    case Channel::Interpolation::Linear:
      if (c.path == Channel::Path::Rotation) return slerp_shorter(key_value(c, k), key_value(c, k + 1), u);
      return glm::mix(key_value(c, k), key_value(c, k + 1), u);
    case Channel::Interpolation::CubicSpline: {
      // Appendix C: p(u) = (2u^3 - 3u^2 + 1) v_k + dt (u^3 - 2u^2 + u) b_k + (-2u^3 + 3u^2) v_k+1
      //                    + dt (u^3 - u^2) a_k+1, with b_k key k's out-tangent and a_k+1 key k+1's in-tangent.
      const glm::dvec4 v0(c.values[3 * k + 1]), b0(c.values[3 * k + 2]);
      const glm::dvec4 a1(c.values[3 * (k + 1)]), v1(c.values[3 * (k + 1) + 1]);
      const double u2 = u * u, u3 = u2 * u;
      return (2.0 * u3 - 3.0 * u2 + 1.0) * v0 + dt * (u3 - 2.0 * u2 + u) * b0 + (-2.0 * u3 + 3.0 * u2) * v1 +
             dt * (u3 - u2) * a1;
    }
  }
  return key_value(c, k);
}

}  // namespace

Camera CameraAnimation::at(double t_s) const {
  const auto fail = [&](double t, const std::string& what) {
    throw InputError(
        fmt::format("{}: animation '{}' of {} at t = {} s: {}", source, shown(name), camera_node, t, what));
  };
  if (std::isnan(t_s)) fail(t_s, "the time is not a number, expected seconds");
  const double t = std::clamp(t_s, start_s, end_s);

  glm::dmat4 world(1.0);
  for (size_t i = 0; i < chain.size(); ++i) {
    const Node& node = chain[i];
    if (node.matrix) {
      if (!node.channels.empty())
        fail(t, fmt::format("chain node {} is given by a matrix and animated; glTF forbids animating such nodes", i));
      world = world * *node.matrix;
      continue;
    }
    glm::dvec3 translation(node.translation), scale(node.scale);
    glm::dvec4 rotation(node.rotation);
    for (const Channel& c : node.channels) {
      const glm::dvec4 v = sample(c, t);
      switch (c.path) {
        case Channel::Path::Translation: translation = glm::dvec3(v); break;
        case Channel::Path::Rotation: rotation = v; break;
        case Channel::Path::Scale: scale = glm::dvec3(v); break;
      }
    }
    // Keys are unit quaternions rounded to float (or to 8/16-bit integers), and a cubic spline
    // between unit keys leaves the sphere: renormalise, as the loader does for static rotations.
    const double length = glm::length(rotation);
    if (!(length > 1e-12) || !std::isfinite(length))
      fail(t, fmt::format("chain node {} has the rotation ({}, {}, {}, {}) there, expected a non-zero quaternion", i,
                          rotation.x, rotation.y, rotation.z, rotation.w));
    rotation /= length;
    const glm::dquat q(rotation.w, rotation.x, rotation.y, rotation.z);
    // T * R * S, as the loader's local_transform.
    world = world * glm::translate(glm::dmat4(1.0), translation) * glm::mat4_cast(q) *
            glm::scale(glm::dmat4(1.0), scale);
  }
  if (!all_finite(world)) fail(t, "the node's world transform is not finite (the chain's transforms overflow)");

  const glm::dmat3 linear(world);
  const glm::dvec3 forward = linear * glm::dvec3(0.0, 0.0, -1.0);
  const glm::dvec3 up = linear * glm::dvec3(0.0, 1.0, 0.0);
  const double forward_len = glm::length(forward), up_len = glm::length(up);
  if (!(forward_len > 0.0) || !(up_len > 0.0) || glm::length(glm::cross(forward / forward_len, up / up_len)) < 1e-6)
    fail(t, "the node's transform collapses the camera's -Z and +Y axes (zero or parallel; expected a rotation, "
            "translation and scale)");
  Camera out;
  out.eye = glm::vec3(world[3]);
  out.target = glm::vec3(glm::dvec3(world[3]) + forward / forward_len);
  out.up = glm::vec3(up / up_len);
  out.yfov_deg = yfov_deg;
  return out;
}

}  // namespace sgb
