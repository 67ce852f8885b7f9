# sgb_core: errors and logging, no dependencies.
add_library(sgb_core STATIC core/log.cpp)
target_include_directories(sgb_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})

# sgb_graph: the render graph's setup and compile phases; no Vulkan device needed (unit-tested).
add_library(sgb_graph STATIC graph/render_graph.cpp graph/render_graph_dump.cpp)
target_link_libraries(sgb_graph PUBLIC sgb_core)

# sgb_image: host images, EXR/PNG/HDR I/O through OpenImageIO, error metrics, false-colour error
# images, golden comparison.
add_library(sgb_image STATIC
  image/image_io.cpp
  image/environment_map.cpp
  image/metrics.cpp
  image/error_image.cpp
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
  passes/sg_direct_pass.cpp
  passes/indirect_pass.cpp
  passes/screen_tiles.cpp
  passes/antialias_pass.cpp
  passes/denoise_pass.cpp
  scene/manifest.cpp
  scene/camera.cpp
  scene/camera_animation.cpp
  scene/sequence.cpp
  scene/gltf_loader.cpp
  scene/bvh.cpp
  scene/embree_scene.cpp
  scene/ray_sets.cpp
  frame/frame.cpp
  frame/distance_rows.cpp
  frame/ray_caster.cpp
  frame/device_scene.cpp)
target_link_libraries(sgb_engine PUBLIC sgb_graph sgb_vk sgb_image glm::glm nlohmann_json::nlohmann_json
  PRIVATE fmt::fmt embree)
# tinygltf stays private: scene.h exposes only sgb types.
target_link_libraries(sgb_engine PRIVATE TinyGLTF::TinyGLTF)

# sgb_reference: the CPU reference path tracer (Embree) that every pass is measured against.
set(SGB_REFERENCE_SOURCES
  reference/brdf.cpp
  reference/environment_light.cpp
  reference/path_tracer.cpp
  reference/reference_io.cpp)
# Cached references are keyed by a hash of the code that traces them (reference_io.h).
set(SGB_REFERENCE_HASHED
  ${CMAKE_CURRENT_SOURCE_DIR}/reference/brdf.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/reference/brdf.h
  ${CMAKE_CURRENT_SOURCE_DIR}/reference/environment_light.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/reference/path_tracer.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/reference/rng.h
  ${CMAKE_CURRENT_SOURCE_DIR}/core/hash.h
  ${CMAKE_CURRENT_SOURCE_DIR}/scene/embree_scene.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/scene/ray_sets.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/image/environment_map.cpp)
set(SGB_REFERENCE_HASH_HEADER ${CMAKE_CURRENT_BINARY_DIR}/generated/reference_source_hash.h)
add_custom_command(OUTPUT ${SGB_REFERENCE_HASH_HEADER}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${SGB_REFERENCE_HASH_HEADER} -DNAME=SGB_REFERENCE_SOURCE_HASH
          "-DSOURCES=${SGB_REFERENCE_HASHED}" -P ${PROJECT_SOURCE_DIR}/cmake/HashSources.cmake
  DEPENDS ${SGB_REFERENCE_HASHED} ${PROJECT_SOURCE_DIR}/cmake/HashSources.cmake
  COMMENT "Hashing the reference tracer's sources" VERBATIM)
add_library(sgb_reference STATIC ${SGB_REFERENCE_SOURCES} ${SGB_REFERENCE_HASH_HEADER})
target_include_directories(sgb_reference PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_link_libraries(sgb_reference PUBLIC sgb_engine PRIVATE fmt::fmt embree nlohmann_json::nlohmann_json)

# sgb_lighting: the environment as spherical Gaussians (issue 6): the fit, rotation, the fit cache.
add_library(sgb_lighting STATIC lighting/env_sg.cpp)
target_link_libraries(sgb_lighting PUBLIC sgb_image sgb_core glm::glm PRIVATE fmt::fmt)
