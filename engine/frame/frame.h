#pragma once
// One frame of the renderer as a render graph. With a scene: primary visibility ("gbuffer", which
// also writes the environment where nothing is hit); without one: the environment seen by the
// camera ("env-background"). Then an optional tone-mapped preview ("tonemap-preview") and readbacks
// of what the caller asked for (radiance, the G-buffer as AOVs). Later issues add SG direct,
// indirect gather and composite passes; outputs that are not requested are culled by the graph.
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "frame/device_scene.h"
#include "graph/graph_executor.h"
#include "passes/persistent_buffer.h"
#include "image/environment_map.h"
#include "image/image.h"
#include "scene/bvh.h"
#include "scene/camera.h"
#include "scene/scene.h"

namespace sgb {

struct FrameSettings {
  uint32_t width = 512;
  uint32_t height = 384;
  Camera camera;
  float env_rotation_deg = 0.0f;
  float env_intensity = 1.0f;
  float exposure_ev = 0.0f;
  bool read_radiance = true;  // read the linear radiance back (for the EXR)
  bool read_preview = false;  // tone-map and read the 8-bit preview back (for a PNG)
  bool read_aovs = false;     // read the G-buffer back as AOV channels (needs a scene)
  bool dump_graph = false;    // fill FrameResult::graph_dump and graph_dot (not free: off when timing)
};

struct FrameResult {
  std::optional<ImageF> radiance;            // RGBA, linear
  std::optional<std::vector<uint8_t>> preview_rgba8;
  std::optional<ImageF> aovs;                // channels named by aov_channel_names()
  graph::ExecutionReport report;
  std::string graph_dump;                    // the compiled graph, text (FrameSettings::dump_graph)
  std::string graph_dot;                     // the same, Graphviz
};

// The G-buffer as EXR channels ("layer.channel"): world position P.XYZ, shading normal N.XYZ,
// geometric normal Ng.XYZ (both facing the camera), view depth Z, albedo.RGB (base colour),
// triangle_id and material_id (-1 where nothing was hit; exact below 2^24), barycentrics bary.UV.
// Misses are 0 except the ids.
const std::vector<std::string>& aov_channel_names();
// The index of an AOV channel by name; throws sgb::Error for a name that is not one.
uint32_t aov_channel(std::string_view name);

class FrameRenderer {
 public:
  explicit FrameRenderer(vk::Context& context, const graph::ExecutorOptions& options = {});
  ~FrameRenderer();

  // Uploads the map (through a graph: staging buffer -> device buffer); replaces any previous one.
  void set_environment(const EnvironmentMap& map);
  // Builds the scene's BVH and uploads both; replaces any previous scene. Without a scene (or with
  // an empty one) frames show the environment only.
  void set_scene(const Scene& scene, const BvhBuildOptions& bvh_options = {});
  const BvhStats* bvh_stats() const { return scene_ ? &bvh_stats_ : nullptr; }
  FrameResult render(const FrameSettings& settings);

  vk::Context& context() { return context_; }
  vk::PipelineCache& pipelines() { return pipelines_; }

 private:
  vk::Context& context_;
  vk::Allocator allocator_;
  vk::PipelineCache pipelines_;
  graph::GraphExecutor executor_;
  std::unique_ptr<passes::PersistentBuffer> env_texels_;
  uint32_t env_width_ = 0;
  uint32_t env_height_ = 0;
  std::unique_ptr<DeviceScene> scene_;
  BvhStats bvh_stats_;
  std::vector<glm::vec3> base_colors_;  // per material, for the albedo AOV
};

}  // namespace sgb
