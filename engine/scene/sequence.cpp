#include "scene/sequence.h"

#include <fmt/format.h>

#include <charconv>
#include <cmath>
#include <filesystem>

#include "core/error.h"
#include "scene/scene.h"

namespace sgb {

namespace {

bool parse_int(const std::string& s, int& out) {
  if (s.empty() || s.size() > 9) return false;
  for (char c : s)
    if (c < '0' || c > '9') return false;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && end == s.data() + s.size();
}

// Rodrigues' rotation of v by `degrees` about the unit `axis`.
glm::dvec3 rotate(const glm::dvec3& v, const glm::dvec3& axis, double degrees) {
  const double a = degrees * (M_PI / 180.0), c = std::cos(a), s = std::sin(a);
  return v * c + glm::cross(axis, v) * s + axis * glm::dot(axis, v) * (1.0 - c);
}

}  // namespace

FrameRange parse_frame_range(const std::string& text, const std::string& option) {
  const auto bad = [&](const std::string& why) {
    return InputError(fmt::format("{} {}: {} (expected a frame range \"A-B\" with 0 <= A <= B, or one frame \"N\")", option,
                                  text, why));
  };
  FrameRange r;
  const size_t dash = text.find('-');
  if (dash == std::string::npos) {
    if (!parse_int(text, r.first)) throw bad("not a frame number");
    r.last = r.first;
  } else {
    if (dash == 0) throw bad("negative frame numbers are not supported");
    if (!parse_int(text.substr(0, dash), r.first) || !parse_int(text.substr(dash + 1), r.last))
      throw bad("not two frame numbers joined by '-'");
    if (r.last < r.first) throw bad(fmt::format("the last frame {} comes before the first {}", r.last, r.first));
  }
  if (r.count() > kMaxSequenceFrames) throw bad(fmt::format("more than {} frames", kMaxSequenceFrames));
  return r;
}

bool has_frame_placeholder(const std::string& pattern) { return pattern.find('#') != std::string::npos; }

std::string frame_path(const std::string& pattern, int frame) {
  const size_t end = pattern.rfind('#');
  if (end == std::string::npos) {
    const std::filesystem::path p(pattern);
    const std::string stem = (p.parent_path() / p.stem()).string();
    return fmt::format("{}{:04d}{}", stem, frame, p.extension().string());
  }
  size_t begin = end;
  while (begin > 0 && pattern[begin - 1] == '#') --begin;
  const size_t width = end - begin + 1;
  return pattern.substr(0, begin) + fmt::format("{:0{}d}", frame, width) + pattern.substr(end + 1);
}

Sequence::Sequence(const SceneManifest& m, const Scene* scene, const SequenceOverrides& o)
    : source_(m.source), base_rotation_deg_(m.env_rotation_deg) {
  using C = SceneManifest::Animation::Camera;
  fps_ = o.fps.value_or(m.animation.fps);
  env_speed_ = o.environment_deg_per_s.value_or(m.animation.environment_deg_per_s);
  still_ = resolve_camera(m, scene);
  if (m.animation.orbit) orbit_ = *m.animation.orbit;
  if (o.orbit_deg_per_s) orbit_.deg_per_s = *o.orbit_deg_per_s;
  const bool has_orbit = m.animation.orbit.has_value() || o.orbit_deg_per_s.has_value();
  const bool has_gltf = scene && scene->camera_animation.has_value();
  C want = o.camera.value_or(m.animation.camera);
  if (o.orbit_deg_per_s && !o.camera) want = C::Orbit;  // asking for an orbit on the command line means it
  switch (want) {
    case C::Auto: motion_ = has_gltf ? Motion::Gltf : has_orbit ? Motion::Orbit : Motion::Static; break;
    case C::Gltf:
      if (!has_gltf)
        throw InputError(fmt::format("{}: the camera should follow the glTF file's animation, but {} has no animation of "
                                     "its camera node (use \"camera\": \"orbit\" or \"static\" in \"animation\", or --camera-motion orbit|static)",
                                     source_, m.gltf_path.empty() ? "the scene" : m.gltf_path));
      motion_ = Motion::Gltf;
      break;
    case C::Orbit:
      if (!has_orbit)
        throw InputError(fmt::format("{}: the camera should orbit, but no speed is given (add \"animation\": {{\"orbit\": "
                                     "{{\"deg_per_s\": 10}}}} to the manifest, or --orbit DEG_PER_S)",
                                     source_));
      motion_ = Motion::Orbit;
      break;
    case C::Static: motion_ = Motion::Static; break;
  }
  if (motion_ == Motion::Gltf) {
    animation_ = *scene->camera_animation;
    // The manifest's field of view still applies; its eye, target and up would fight the animation.
    if (m.camera.yfov_deg) animation_->yfov_deg = *m.camera.yfov_deg;
  }
  // The default centre: the scene's (a glTF camera's target is only a unit in front of it), else the
  // camera's target.
  if (motion_ == Motion::Orbit && !orbit_.center)
    orbit_.center = scene && !scene->positions.empty() ? 0.5f * (scene->bounds_min + scene->bounds_max) : still_.target;
}

SequenceFrame Sequence::at(int frame) const {
  SequenceFrame f;
  f.frame = frame;
  f.time_s = double(frame - 1) / fps_;
  f.camera = still_;
  if (motion_ == Motion::Gltf) {
    f.camera = animation_->at(f.time_s);
  } else if (motion_ == Motion::Orbit) {
    // The whole camera turns about the axis through the centre: eye, target and up alike, so the
    // frame stays a valid camera at every angle.
    const glm::dvec3 c(*orbit_.center), axis(orbit_.axis);
    const double degrees = orbit_.deg_per_s * f.time_s;
    f.camera.eye = glm::vec3(c + rotate(glm::dvec3(still_.eye) - c, axis, degrees));
    f.camera.target = glm::vec3(c + rotate(glm::dvec3(still_.target) - c, axis, degrees));
    f.camera.up = glm::vec3(rotate(glm::dvec3(still_.up), axis, degrees));
  }
  f.env_rotation_deg = float(std::fmod(double(base_rotation_deg_) + env_speed_ * f.time_s, 360.0));
  return f;
}

std::string Sequence::describe() const {
  std::string camera;
  switch (motion_) {
    case Motion::Static: camera = "static camera"; break;
    case Motion::Gltf:
      camera = fmt::format("camera from the glTF animation '{}' ({:.3g}-{:.3g} s)", animation_->name, animation_->start_s,
                           animation_->end_s);
      break;
    case Motion::Orbit:
      camera = fmt::format("camera orbiting at {:g} deg/s about ({:g}, {:g}, {:g}) through ({:g}, {:g}, {:g})",
                           orbit_.deg_per_s, orbit_.axis.x, orbit_.axis.y, orbit_.axis.z, orbit_.center->x,
                           orbit_.center->y, orbit_.center->z);
      break;
  }
  return fmt::format("{} fps, {}, environment {}", fps_, camera,
                     env_speed_ == 0.0 ? std::string("still") : fmt::format("turning at {:g} deg/s", env_speed_));
}

}  // namespace sgb
