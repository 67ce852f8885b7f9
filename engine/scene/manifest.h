#pragma once
// Scene manifests: a small JSON file naming what to render: the glTF scene, the environment map,
// its rotation and intensity, the camera and the render settings. Paths are relative to the
// manifest's folder. Unknown keys and wrong types are errors naming the file and the key.
//
//   {
//     "name": "paper",
//     "gltf": "paper_scene.glb",
//     "environment": { "file": "rooitou_park_1k.hdr", "rotation_deg": 0, "intensity": 1 },
//     "camera": { "eye": [1.6, 1.1, 2.2], "target": [0, 0.3, 0], "up": [0, 1, 0], "yfov_deg": 40 },
//     "render": { "width": 512, "height": 384, "exposure_ev": 0 },
//     "animation": { "fps": 24, "camera": "auto", "environment_deg_per_s": 15,
//                    "orbit": { "deg_per_s": 10, "center": [0, 0.3, 0], "axis": [0, 1, 0] } }
//   }
//
// "gltf" is optional (without it the frame shows the environment only). The camera comes from the
// glTF file's first perspective camera node; each key of "camera" overrides that camera's value.
// Without either, the camera frames the scene's bounds (resolve_camera). An environment map
// (.hdr, .exr) given instead of a manifest is rendered with the defaults.
//
// "animation" describes sequences (render --frames, engine/scene/sequence.h): frame f shows time
// (f - 1) / fps. "camera" picks the camera's motion: "gltf" (the glTF file's animation of its camera
// node), "orbit" (the still camera turned about "orbit.axis" through "orbit.center", default the
// centre of the scene's bounds, at "orbit.deg_per_s"), "static", or "auto" (the glTF animation when the file has
// one, else the orbit when it is given, else static). The environment turns about +Y at
// "environment_deg_per_s" on top of "environment.rotation_deg" (the SG fit is reused: lobes rotate).
#include <cstdint>
#include <optional>
#include <string>

#include "scene/camera.h"

namespace sgb {

struct SceneManifest {
  std::string source;            // the manifest (or environment map) path as given
  std::string name;
  std::string gltf_path;         // resolved against the manifest's folder; empty: no geometry
  std::string environment_path;  // resolved against the manifest's folder
  float env_rotation_deg = 0.0f;
  float env_intensity = 1.0f;
  struct CameraOverride {
    std::optional<glm::vec3> eye, target, up;
    std::optional<float> yfov_deg;
    bool any() const { return eye || target || up || yfov_deg; }
  } camera;
  uint32_t width = 512;
  uint32_t height = 384;
  float exposure_ev = 0.0f;
  struct Animation {
    enum class Camera { Auto, Gltf, Orbit, Static } camera = Camera::Auto;
    double fps = 24.0;
    double environment_deg_per_s = 0.0;
    struct Orbit {
      double deg_per_s = 0.0;
      std::optional<glm::vec3> center;  // default: the centre of the scene's bounds (no scene: the camera's target)
      glm::vec3 axis{0.0f, 1.0f, 0.0f};  // unit length
    };
    std::optional<Orbit> orbit;
  } animation;
};

constexpr uint32_t kMaxImageSide = 16384;

// Throws sgb::InputError naming the file, the key, what was expected and what was found.
SceneManifest load_scene(const std::string& path);

struct Scene;
// The camera to render with: the manifest's keys over the glTF camera; without a glTF camera, over
// one that frames the scene's bounds from the front right and above (yfov 40); without a scene,
// over the paper scene's camera. Throws sgb::InputError (naming the manifest) for a degenerate result.
Camera resolve_camera(const SceneManifest& manifest, const Scene* scene);

}  // namespace sgb
