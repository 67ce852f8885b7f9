#pragma once
// One frame of the renderer as a render graph. For now: the environment seen by the camera
// ("env-background"), an optional tone-mapped preview ("tonemap-preview"), and readbacks of what
// the caller asked for. Later issues add the G-buffer, SG direct, indirect gather and composite
// passes to build_frame_graph(); outputs that are not requested are culled by the graph.
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "graph/graph_executor.h"
#include "image/environment_map.h"
#include "image/image.h"
#include "scene/camera.h"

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
  bool dump_graph = false;    // fill FrameResult::graph_dump and graph_dot (not free: off when timing)
};

struct FrameResult {
  std::optional<ImageF> radiance;            // RGBA, linear
  std::optional<std::vector<uint8_t>> preview_rgba8;
  graph::ExecutionReport report;
  std::string graph_dump;                    // the compiled graph, text (FrameSettings::dump_graph)
  std::string graph_dot;                     // the same, Graphviz
};

class FrameRenderer {
 public:
  explicit FrameRenderer(vk::Context& context, const graph::ExecutorOptions& options = {});
  ~FrameRenderer();

  // Uploads the map (through a graph: staging buffer -> device buffer); replaces any previous one.
  void set_environment(const EnvironmentMap& map);
  FrameResult render(const FrameSettings& settings);

  vk::Context& context() { return context_; }
  vk::PipelineCache& pipelines() { return pipelines_; }

 private:
  vk::Context& context_;
  vk::Allocator allocator_;
  vk::PipelineCache pipelines_;
  graph::GraphExecutor executor_;
  vk::Buffer env_texels_;
  graph::ImportedPhysical env_physical_;
  uint32_t env_width_ = 0;
  uint32_t env_height_ = 0;
};

}  // namespace sgb
