# Test labels: unit (no device), gpu (lavapipe or a GPU, validation layer on), golden (images).
# Each gtest case is its own ctest test (gtest_discover_tests), so failures are named.
set(SGB_TEST_DATA_DIR ${CMAKE_CURRENT_SOURCE_DIR})
set(SGB_SCENES_DIR ${PROJECT_SOURCE_DIR}/scenes)

function(sgb_add_test name label)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE GTest::gtest GTest::gtest_main fmt::fmt)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})  # support/*.h
  target_compile_definitions(${name} PRIVATE
    SGB_TEST_DATA_DIR="${SGB_TEST_DATA_DIR}"
    SGB_SCENES_DIR="${SGB_SCENES_DIR}"
    SGB_TEST_OUTPUT_DIR="${CMAKE_BINARY_DIR}/test-output")
  gtest_discover_tests(${name} PROPERTIES LABELS ${label} DISCOVERY_TIMEOUT 60)
endfunction()

sgb_add_test(render_graph_test unit unit/render_graph_test.cpp)
target_link_libraries(render_graph_test PRIVATE sgb_graph)

sgb_add_test(image_test unit unit/image_test.cpp)
target_link_libraries(image_test PRIVATE sgb_image OpenImageIO::OpenImageIO)

sgb_add_test(error_image_test unit unit/error_image_test.cpp)
target_link_libraries(error_image_test PRIVATE sgb_image OpenImageIO::OpenImageIO)

sgb_add_test(gltf_test unit unit/gltf_test.cpp unit/gltf_corpus_test.cpp)
target_link_libraries(gltf_test PRIVATE sgb_engine)

# The malformed-glTF corpus again under AddressSanitizer and UBSan: the loader and the log are
# compiled here with the sanitizers; tinygltf is the uninstrumented Debian library, but ASan still
# checks its memcpy/memset through interceptors. UBSan findings abort, so they fail the test.
add_executable(gltf_corpus_asan
  unit/gltf_corpus_test.cpp
  ${PROJECT_SOURCE_DIR}/engine/scene/gltf_loader.cpp
  ${PROJECT_SOURCE_DIR}/engine/core/log.cpp)
target_include_directories(gltf_corpus_asan PRIVATE ${PROJECT_SOURCE_DIR}/engine ${PROJECT_SOURCE_DIR}/shaders)
target_link_libraries(gltf_corpus_asan PRIVATE
  TinyGLTF::TinyGLTF fmt::fmt glm::glm nlohmann_json::nlohmann_json GTest::gtest GTest::gtest_main)
target_compile_definitions(gltf_corpus_asan PRIVATE SGB_TEST_DATA_DIR="${SGB_TEST_DATA_DIR}")
set(SGB_SANITIZE_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
target_compile_options(gltf_corpus_asan PRIVATE ${SGB_SANITIZE_FLAGS} -g)
target_link_options(gltf_corpus_asan PRIVATE ${SGB_SANITIZE_FLAGS})
gtest_discover_tests(gltf_corpus_asan TEST_PREFIX "asan." PROPERTIES LABELS unit DISCOVERY_TIMEOUT 60)

# The glTF camera animation (issue 8): samplers against hand-computed values, and the loader's checks.
sgb_add_test(camera_animation_test unit unit/camera_animation_test.cpp)
target_link_libraries(camera_animation_test PRIVATE sgb_engine)

sgb_add_test(bvh_test unit unit/bvh_test.cpp)
target_link_libraries(bvh_test PRIVATE sgb_engine)

sgb_add_test(distance_rows_test unit unit/distance_rows_test.cpp)
target_link_libraries(distance_rows_test PRIVATE sgb_engine)

sgb_add_test(pixel_samples_test unit unit/pixel_samples_test.cpp)
target_link_libraries(pixel_samples_test PRIVATE sgb_core glm::glm)
target_include_directories(pixel_samples_test PRIVATE ${PROJECT_SOURCE_DIR}/engine)

sgb_add_test(indirect_tiles_test unit unit/indirect_tiles_test.cpp)
target_link_libraries(indirect_tiles_test PRIVATE sgb_engine)

sgb_add_test(gpu_runtime_test gpu gpu/runtime_test.cpp)
target_link_libraries(gpu_runtime_test PRIVATE sgb_engine)

sgb_add_test(gpu_frame_test gpu gpu/frame_test.cpp)
target_link_libraries(gpu_frame_test PRIVATE sgb_engine)

sgb_add_test(bvh_traversal_test gpu gpu/bvh_traversal_test.cpp)
target_link_libraries(bvh_traversal_test PRIVATE sgb_engine)

sgb_add_test(golden_test golden golden/golden_test.cpp)
target_link_libraries(golden_test PRIVATE sgb_engine sgb_bake sgb_lighting)

sgb_add_test(tools_test tools tools/tools_test.cpp)
target_link_libraries(tools_test PRIVATE sgb_image OpenImageIO::OpenImageIO nlohmann_json::nlohmann_json)  # OIIO: reads PNGs back
target_compile_definitions(tools_test PRIVATE
  SGB_RENDER_EXE="$<TARGET_FILE:sgb_render>"
  SGB_TIME_EXE="$<TARGET_FILE:sgb_time>"
  SGB_COMPARE_EXE="$<TARGET_FILE:sgb_compare>"
  SGB_REFERENCE_EXE="$<TARGET_FILE:sgb_reference_tool>")
add_dependencies(tools_test sgb_render sgb_time sgb_compare sgb_reference_tool)

sgb_add_test(gpu_gbuffer_test gpu gpu/gbuffer_test.cpp)
target_link_libraries(gpu_gbuffer_test PRIVATE sgb_engine)

sgb_add_test(manifest_test unit unit/manifest_test.cpp)
target_link_libraries(manifest_test PRIVATE sgb_engine)

# The reference path tracer against closed forms (CPU only).
sgb_add_test(reference_test unit reference/brdf_test.cpp reference/tracer_test.cpp)
target_link_libraries(reference_test PRIVATE sgb_reference)

sgb_add_test(gpu_reference_agreement_test gpu gpu/reference_agreement_test.cpp)
target_link_libraries(gpu_reference_agreement_test PRIVATE sgb_reference)

# The bake service (issue 5).
sgb_add_test(bake_file_test unit bake/bake_file_test.cpp)
target_link_libraries(bake_file_test PRIVATE sgb_bake_file)
sgb_add_test(cpu_bake_test unit bake/cpu_bake_test.cpp)
target_link_libraries(cpu_bake_test PRIVATE sgb_bake)
sgb_add_test(hemisphere_test unit bake/hemisphere_test.cpp)
target_link_libraries(hemisphere_test PRIVATE sgb_shaders)
sgb_add_test(pca_test unit bake/pca_test.cpp)
target_link_libraries(pca_test PRIVATE sgb_bake)
sgb_add_test(gpu_bake_maps_test gpu gpu/bake_maps_test.cpp)
target_link_libraries(gpu_bake_maps_test PRIVATE sgb_bake)
sgb_add_test(bake_service_test unit bake/bake_service_test.cpp)
target_link_libraries(bake_service_test PRIVATE sgb_bake)
target_compile_definitions(tools_test PRIVATE SGB_BAKE_EXE="$<TARGET_FILE:sgb_bake_tool>"
                                             SGB_BENCH_BAKE_EXE="$<TARGET_FILE:sgb_bench_bake>")
add_dependencies(tools_test sgb_bake_tool sgb_bench_bake)
sgb_add_test(gpu_bake_service_test gpu gpu/bake_service_gpu_test.cpp)
target_link_libraries(gpu_bake_service_test PRIVATE sgb_bake)
sgb_add_test(visibility_test unit bake/visibility_test.cpp)
target_link_libraries(visibility_test PRIVATE sgb_bake)
sgb_add_test(gpu_device_pca_test gpu gpu/device_pca_test.cpp)
target_link_libraries(gpu_device_pca_test PRIVATE sgb_bake)
sgb_add_test(gpu_bake_visibility_test gpu gpu/bake_visibility_test.cpp)
target_link_libraries(gpu_bake_visibility_test PRIVATE sgb_bake)

# The SG direct pass (issue 6).
sgb_add_test(gpu_sg_direct_test gpu gpu/sg_direct_test.cpp)
target_link_libraries(gpu_sg_direct_test PRIVATE sgb_bake sgb_lighting)

# The environment as spherical Gaussians (issue 6).
sgb_add_test(env_sg_test unit unit/env_sg_test.cpp)
target_link_libraries(env_sg_test PRIVATE sgb_lighting)

# The SG toolkit, shaders/shared/sg.h (issue 6): host against double quadrature, and on the device.
sgb_add_test(sg_test unit unit/sg_test.cpp)
target_link_libraries(sg_test PRIVATE sgb_shaders)
sgb_add_test(gpu_sg_test gpu gpu/sg_gpu_test.cpp)
target_link_libraries(gpu_sg_test PRIVATE sgb_engine)

# The indirect gather (issue 7).
sgb_add_test(gpu_indirect_test gpu gpu/indirect_test.cpp)
target_link_libraries(gpu_indirect_test PRIVATE sgb_bake)

# Antialiasing (issue 24): the stack of sub-samples, adaptive against uniform, accumulation.
sgb_add_test(gpu_antialias_test gpu gpu/antialias_test.cpp)
target_link_libraries(gpu_antialias_test PRIVATE sgb_bake)
sgb_add_test(gpu_denoise_test gpu gpu/denoise_test.cpp)
target_link_libraries(gpu_denoise_test PRIVATE sgb_bake)

# The time-vs-error benchmark's Pareto front and SVG plot (tools/bench_plot.h, header-only).
sgb_add_test(bench_plot_test unit unit/bench_plot_test.cpp)
target_include_directories(bench_plot_test PRIVATE ${PROJECT_SOURCE_DIR}/tools ${PROJECT_SOURCE_DIR}/engine)
