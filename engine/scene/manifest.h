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
//     "render": { "width": 512, "height": 384, "exposure_ev": 0 }
//   }
//
// "gltf" is optional (without it the frame shows the environment only). The camera comes from the
// glTF file's first perspective camera node; each key of "camera" overrides that camera's value.
// Without either, the camera frames the scene's bounds (resolve_camera). An environment map
// (.hdr, .exr) given instead of a manifest is rendered with the defaults.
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
