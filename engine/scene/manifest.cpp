#include "scene/manifest.h"

#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>

#include "core/error.h"
#include "scene/scene.h"

namespace sgb {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr uint64_t kMaxManifestBytes = 1 << 20;

std::string lower_ext(const std::string& path) {
  std::string e = fs::path(path).extension().string();
  for (char& c : e) c = char(std::tolower(static_cast<unsigned char>(c)));
  return e;
}

struct Reader {
  const std::string& file;

  [[noreturn]] void fail(const std::string& key, const std::string& what) const {
    throw InputError(fmt::format("{}: '{}': {}", file, key, what));
  }
  void only_keys(const json& obj, const std::string& where, const std::set<std::string>& allowed) const {
    if (!obj.is_object()) fail(where, fmt::format("expected an object, found {}", obj.type_name()));
    for (auto it = obj.begin(); it != obj.end(); ++it) {
      if (!allowed.count(it.key())) {
        std::string list;
        for (const auto& k : allowed) list += (list.empty() ? "" : ", ") + k;
        fail(where.empty() ? it.key() : where + "." + it.key(), fmt::format("unknown key (allowed here: {})", list));
      }
    }
  }
  double number(const json& v, const std::string& key, double lo, double hi) const {
    if (!v.is_number()) fail(key, fmt::format("expected a number, found {} ({})", v.type_name(), v.dump()));
    double d = v.get<double>();
    if (!std::isfinite(d) || d < lo || d > hi) fail(key, fmt::format("expected a number in [{}, {}], found {}", lo, hi, v.dump()));
    return d;
  }
  uint32_t integer(const json& v, const std::string& key, uint32_t lo, uint32_t hi) const {
    if (!v.is_number_integer() && !v.is_number_unsigned())
      fail(key, fmt::format("expected an integer, found {} ({})", v.type_name(), v.dump()));
    int64_t i = v.get<int64_t>();
    if (i < lo || i > hi) fail(key, fmt::format("expected an integer in [{}, {}], found {}", lo, hi, i));
    return uint32_t(i);
  }
  glm::vec3 vec3(const json& v, const std::string& key) const {
    if (!v.is_array() || v.size() != 3) fail(key, fmt::format("expected an array of 3 numbers, found {}", v.dump()));
    glm::vec3 r;
    for (int i = 0; i < 3; ++i) r[i] = float(number(v[size_t(i)], fmt::format("{}[{}]", key, i), -1e9, 1e9));
    return r;
  }
  std::string string(const json& v, const std::string& key) const {
    if (!v.is_string() || v.get<std::string>().empty()) fail(key, fmt::format("expected a non-empty string, found {}", v.dump()));
    return v.get<std::string>();
  }
};

}  // namespace

SceneManifest load_scene(const std::string& path) {
  SceneManifest m;
  m.source = path;
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError(fmt::format("{}: no such file (expected a scene manifest .json or an environment map .hdr/.exr)", path));
  if (fs::is_directory(path, ec)) throw InputError(fmt::format("{}: is a folder, expected a scene manifest .json or an environment map .hdr/.exr", path));

  const std::string ext = lower_ext(path);
  if (ext == ".hdr" || ext == ".exr") {
    m.name = fs::path(path).stem().string();
    m.environment_path = path;
    return m;
  }
  if (ext != ".json")
    throw InputError(fmt::format("{}: unsupported scene file type '{}' (expected .json manifest, .hdr or .exr)", path, ext));

  uint64_t size = fs::file_size(path, ec);
  if (ec || size > kMaxManifestBytes)
    throw InputError(fmt::format("{}: manifest is {} bytes, more than the {} allowed", path, size, kMaxManifestBytes));
  std::ifstream in(path);
  json doc;
  try {
    doc = json::parse(in);
  } catch (const json::parse_error& e) {
    throw InputError(fmt::format("{}: not valid JSON: {}", path, e.what()));
  }
  Reader r{path};
  r.only_keys(doc, "", {"name", "gltf", "environment", "camera", "render", "animation"});
  m.name = doc.contains("name") ? r.string(doc["name"], "name") : fs::path(path).stem().string();

  if (doc.contains("gltf")) {
    fs::path gltf = r.string(doc["gltf"], "gltf");
    if (gltf.is_relative()) gltf = fs::path(path).parent_path() / gltf;
    if (!fs::exists(gltf, ec)) r.fail("gltf", fmt::format("{} does not exist (expected a .gltf or .glb file)", gltf.string()));
    m.gltf_path = gltf.lexically_normal().string();
  }

  if (!doc.contains("environment")) r.fail("environment", "missing: a manifest must name an environment map");
  const json& env = doc["environment"];
  r.only_keys(env, "environment", {"file", "rotation_deg", "intensity"});
  if (!env.contains("file")) r.fail("environment.file", "missing: the environment map (.hdr or .exr)");
  fs::path file = r.string(env["file"], "environment.file");
  if (file.is_relative()) file = fs::path(path).parent_path() / file;
  if (!fs::exists(file, ec)) r.fail("environment.file", fmt::format("{} does not exist", file.string()));
  m.environment_path = file.lexically_normal().string();
  if (env.contains("rotation_deg")) m.env_rotation_deg = float(r.number(env["rotation_deg"], "environment.rotation_deg", -36000, 36000));
  if (env.contains("intensity")) m.env_intensity = float(r.number(env["intensity"], "environment.intensity", 0, 1e6));

  if (doc.contains("camera")) {
    const json& cam = doc["camera"];
    r.only_keys(cam, "camera", {"eye", "target", "up", "yfov_deg"});
    if (cam.contains("eye")) m.camera.eye = r.vec3(cam["eye"], "camera.eye");
    if (cam.contains("target")) m.camera.target = r.vec3(cam["target"], "camera.target");
    if (cam.contains("up")) m.camera.up = r.vec3(cam["up"], "camera.up");
    if (cam.contains("yfov_deg")) m.camera.yfov_deg = float(r.number(cam["yfov_deg"], "camera.yfov_deg", 0.01, 179.0));
    // A complete camera can be checked now; a partial one once the glTF camera is known.
    if (m.camera.eye && m.camera.target) {
      try {
        camera_frame(resolve_camera(m, nullptr));
      } catch (const InputError& e) {
        r.fail("camera", e.what());
      }
    }
  }
  if (doc.contains("render")) {
    const json& ren = doc["render"];
    r.only_keys(ren, "render", {"width", "height", "exposure_ev"});
    if (ren.contains("width")) m.width = r.integer(ren["width"], "render.width", 1, kMaxImageSide);
    if (ren.contains("height")) m.height = r.integer(ren["height"], "render.height", 1, kMaxImageSide);
    if (ren.contains("exposure_ev")) m.exposure_ev = float(r.number(ren["exposure_ev"], "render.exposure_ev", -64, 64));
  }
  if (doc.contains("animation")) {
    const json& an = doc["animation"];
    r.only_keys(an, "animation", {"fps", "camera", "environment_deg_per_s", "orbit"});
    SceneManifest::Animation& a = m.animation;
    if (an.contains("fps")) a.fps = r.number(an["fps"], "animation.fps", 1e-3, 1e4);
    if (an.contains("environment_deg_per_s"))
      a.environment_deg_per_s = r.number(an["environment_deg_per_s"], "animation.environment_deg_per_s", -1e5, 1e5);
    if (an.contains("camera")) {
      const std::string c = r.string(an["camera"], "animation.camera");
      using C = SceneManifest::Animation::Camera;
      if (c == "auto") a.camera = C::Auto;
      else if (c == "gltf") a.camera = C::Gltf;
      else if (c == "orbit") a.camera = C::Orbit;
      else if (c == "static") a.camera = C::Static;
      else r.fail("animation.camera", fmt::format("expected \"auto\", \"gltf\", \"orbit\" or \"static\", found \"{}\"", c));
    }
    if (an.contains("orbit")) {
      const json& o = an["orbit"];
      r.only_keys(o, "animation.orbit", {"deg_per_s", "center", "axis"});
      SceneManifest::Animation::Orbit orbit;
      if (!o.contains("deg_per_s")) r.fail("animation.orbit.deg_per_s", "missing: the orbit's speed in degrees per second");
      orbit.deg_per_s = r.number(o["deg_per_s"], "animation.orbit.deg_per_s", -1e5, 1e5);
      if (o.contains("center")) orbit.center = r.vec3(o["center"], "animation.orbit.center");
      if (o.contains("axis")) {
        const glm::vec3 axis = r.vec3(o["axis"], "animation.orbit.axis");
        if (!(glm::length(axis) > 1e-6f)) r.fail("animation.orbit.axis", fmt::format("expected a nonzero vector, found {}", o["axis"].dump()));
        orbit.axis = glm::normalize(axis);
      }
      a.orbit = orbit;
    }
    if (a.camera == SceneManifest::Animation::Camera::Orbit && !a.orbit)
      r.fail("animation.camera", "\"orbit\" needs an \"animation.orbit\" object with \"deg_per_s\"");
  }
  return m;
}

Camera resolve_camera(const SceneManifest& m, const Scene* scene) {
  Camera c;  // the paper scene's camera
  if (scene && scene->camera) {
    c = *scene->camera;
  } else if (scene && !scene->positions.empty()) {
    // Frame the bounding sphere from the front right and above, with a little margin.
    const glm::vec3 centre = 0.5f * (scene->bounds_min + scene->bounds_max);
    const float radius = std::max(0.5f * glm::length(scene->bounds_max - scene->bounds_min), 1e-6f);
    c.yfov_deg = 40.0f;
    const float distance = 1.1f * radius / std::sin(0.5f * c.yfov_deg * float(M_PI / 180.0));
    c.eye = centre + distance * glm::normalize(glm::vec3(0.6f, 0.45f, 1.0f));
    c.target = centre;
    c.up = glm::vec3(0.0f, 1.0f, 0.0f);
  }
  if (m.camera.eye) c.eye = *m.camera.eye;
  if (m.camera.target) c.target = *m.camera.target;
  if (m.camera.up) c.up = *m.camera.up;
  if (m.camera.yfov_deg) c.yfov_deg = *m.camera.yfov_deg;
  try {
    camera_frame(c);
  } catch (const InputError& e) {
    throw InputError(fmt::format("{}: 'camera': {} (after applying the manifest's camera keys to the {} camera)", m.source,
                                 e.what(), scene && scene->camera ? "glTF file's" : "default"));
  }
  return c;
}

}  // namespace sgb
