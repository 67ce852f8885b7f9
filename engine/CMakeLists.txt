# sgb_core: errors and logging, no dependencies.
add_library(sgb_core STATIC core/log.cpp)
target_include_directories(sgb_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})

# sgb_graph: the render graph's setup and compile phases; no Vulkan device needed (unit-tested).
add_library(sgb_graph STATIC graph/render_graph.cpp graph/render_graph_dump.cpp)
target_link_libraries(sgb_graph PUBLIC sgb_core)

# sgb_image: host images, EXR/PNG/HDR I/O through OpenImageIO, error metrics, golden comparison.
add_library(sgb_image STATIC
  image/image_io.cpp
  image/environment_map.cpp
  image/metrics.cpp
  image/golden.cpp
  image/png_srgb8.cpp)
target_link_libraries(sgb_image PUBLIC sgb_core PRIVATE OpenImageIO::OpenImageIO fmt::fmt)

# sgb_vk: the Vulkan runtime (instance/device selection, validation messenger, allocator,
# buffers and images, descriptors, compute pipelines, submission, upload and readback).
add_library(sgb_vk STATIC
  vk/context.cpp
  vk/memory.cpp
  vk/resources.cpp
  vk/pipeline.cpp
  vk/commands.cpp)
target_link_libraries(sgb_vk PUBLIC sgb_core Vulkan::Vulkan sgb_shaders PRIVATE fmt::fmt)

# sgb_engine: the graph executor, the passes and the scene description.
add_library(sgb_engine STATIC
  graph/graph_executor.cpp
  passes/env_background_pass.cpp
  passes/copy_passes.cpp
  passes/tonemap_pass.cpp
  passes/persistent_buffer.cpp
  passes/ray_cast_pass.cpp
  passes/gbuffer_pass.cpp
  scene/manifest.cpp
  scene/camera.cpp
  scene/gltf_loader.cpp
  scene/bvh.cpp
  scene/embree_scene.cpp
  scene/ray_sets.cpp
  frame/frame.cpp
  frame/ray_caster.cpp
  frame/device_scene.cpp)
target_link_libraries(sgb_engine PUBLIC sgb_graph sgb_vk sgb_image glm::glm nlohmann_json::nlohmann_json
  PRIVATE fmt::fmt embree)
# tinygltf stays private: scene.h exposes only sgb types.
target_link_libraries(sgb_engine PRIVATE TinyGLTF::TinyGLTF)
